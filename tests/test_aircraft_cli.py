"""``hafc linearize``: JSON output against NASA's numbers, and one-line user errors."""

import json

import numpy as np
import pytest

from hafc_jax.cli.main import main


@pytest.fixture(scope="module")
def capsys_module():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(
            ["linearize", "--damage", "0", "--eas-kt", "75", "--altitude-ft", "300", "--json"]
        )
    assert rc == 0
    return json.loads(buf.getvalue())


def test_linearize_json(capsys_module):
    out = capsys_module
    t = out["trim"]
    assert t["alpha_deg"] == pytest.approx(5.5583, abs=1e-3)
    assert t["elevator_deg"] == pytest.approx(0.0953, abs=1e-3)
    assert t["aileron_deg"] == pytest.approx(-0.7191, abs=1e-3)
    assert t["rudder_deg"] == pytest.approx(-0.0045, abs=1e-3)
    assert t["throttle_pct"] == pytest.approx(33.07, abs=1e-2)
    assert t["tas_kt"] == pytest.approx(75.330, abs=1e-2)
    assert "alpha_deg" not in out  # the trim once, under "trim"
    lon_A = np.array(out["longitudinal"]["A"])
    lon_B = np.array(out["longitudinal"]["B"])
    lat_A = np.array(out["lateral"]["A"])
    lat_B = np.array(out["lateral"]["B"])
    assert lon_A.shape == (4, 4) and lon_B.shape == (4, 1)
    assert lat_A.shape == (4, 4) and lat_B.shape == (4, 2)
    assert lon_A[2, 1] == pytest.approx(-39.5362, rel=0.02)
    assert lon_B[2, 0] == pytest.approx(-0.68909, rel=0.02)
    assert lat_A[1, 0] == pytest.approx(-82.51363, rel=0.02)
    assert lat_B[1, 0] == pytest.approx(-0.79739, rel=0.02)
    assert lat_B[2, 1] == pytest.approx(-0.39858, rel=0.02)


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["linearize", "--damage", "9"], "--damage"),
        (["linearize", "--eas-kt", "-10"], "--eas-kt"),
        (["linearize", "--altitude-ft", "-50"], "--altitude-ft"),
        (["linearize", "--damage", "4", "--eas-kt", "60", "--json"], "does not trim"),
    ],
)
def test_bad_input_is_a_one_line_user_error(capsys, argv, needle):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
