"""Issue 11 item 4: hafc_jax.export against independent tools. python-control's own
stability_margins on the StateSpace / TransferFunction that export builds from a results file
equal the margins `hafc analyze` stored, to 1e-9; a MATLAB file read back by scipy.io holds
the linearize report's matrices bit for bit; `hafc linearize --format mat|python-control`."""

from __future__ import annotations

import json
import sys

import h5py
import numpy as np
import pytest
from workflow_common import TINY_LINEAR_CONFIG

from hafc_jax.cli.main import main

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")  # python-control's nan checks
control = pytest.importorskip("control")
sio = pytest.importorskip("scipy.io")
pytest.importorskip("hafc_jax.closed_loop")

CONFIG = (
    TINY_LINEAR_CONFIG
    + """kp = [2.0, 3.0, 12.0]
ki = [2.5, 3.0, 36.0]
"""
)


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    d = tmp_path_factory.mktemp("wfexport")
    (d / "lin.toml").write_text(CONFIG)
    spec = d / "s.toml"
    spec.write_text('name = "s"\nbase = "lin.toml"\n[output]\nhistories = false\n'
                    "[grid]\ngamma = [0.0, 100.0, 1000.0]\nmu = [0.0, 0.5]\n")  # fmt: skip
    out = d / "s.h5"
    assert main(["sweep", str(spec), "-o", str(out), "--no-progress"]) == 0
    assert main(["analyze", str(out)]) == 0
    return out


def _all_delay_margin(sys_):
    """MATLAB allmargin's delay margin from python-control's own crossovers (returnall)."""
    _, pm, _, _, wgc, _ = control.stability_margins(sys_, returnall=True)
    pm, wgc = np.atleast_1d(pm), np.atleast_1d(wgc)
    keep = wgc > 0
    if not keep.any():
        return np.inf
    return float(np.min(np.mod(pm[keep], 360.0) * np.pi / 180.0 / wgc[keep]))


@pytest.mark.parametrize("form", ["statespace", "tf"])
def test_python_control_margins_equal_the_stored_analysis(analysed, form):
    from hafc_jax.export import file_loops

    with h5py.File(analysed, "r") as f:
        g = f["analysis"]
        stored = {k: g[k][...] for k in g if k.startswith(("plant_", "lr_"))}
    checked = 0
    for c in range(6):
        for i, axis in enumerate("pqr"):
            loops = file_loops(analysed, c, axis, statespace_form=form == "statespace")
            for prefix, loop in (("plant", "plant_input"), ("lr", "learning_rate")):
                sys_ = loops[loop]
                row = {k: stored[f"{prefix}_{k}"][c, i] for k in (
                    "gain_margin", "phase_margin_deg", "gain_crossover_freq",
                    "phase_crossover_freq", "delay_margin_s", "closed_loop_stable")}  # fmt: skip
                want = row.__getitem__
                if form == "statespace":
                    assert isinstance(sys_, control.StateSpace)
                else:
                    assert isinstance(sys_, control.TransferFunction)
                if prefix == "lr" and c in (0, 1):
                    continue  # Gamma = 0: the learning-rate loop is identically zero
                gm, pm, _, wpc, wgc, _ = control.stability_margins(sys_)
                if np.isfinite(want("gain_margin")) or form == "tf":
                    np.testing.assert_allclose(gm, want("gain_margin"), rtol=1e-9)
                else:  # no phase crossover: the realisation's round trip to a transfer
                    assert gm > 1e12  # function (inside python-control) leaves ~1e-17 terms
                np.testing.assert_allclose(pm, want("phase_margin_deg"), rtol=1e-9)
                if np.isfinite(want("gain_crossover_freq")):
                    np.testing.assert_allclose(wgc, want("gain_crossover_freq"), rtol=1e-9)
                if np.isfinite(want("phase_crossover_freq")):
                    np.testing.assert_allclose(wpc, want("phase_crossover_freq"), rtol=1e-9)
                np.testing.assert_allclose(
                    _all_delay_margin(sys_), want("delay_margin_s"), rtol=1e-9
                )
                # closed-loop stability from python-control's feedback poles
                poles = control.poles(control.feedback(sys_, 1))
                assert bool(np.all(poles.real < 0)) == bool(want("closed_loop_stable"))
                checked += 1
    assert checked >= 20
    with h5py.File(analysed, "r") as f:  # the grid has finite margins to compare
        assert np.isfinite(f["analysis/plant_phase_margin_deg"][...]).all()


def test_loop_tf_is_the_closed_form():
    from hafc_jax.export import loop_transfer_functions

    kp, ki, g, c = 12.0, 36.0, 50.0, 0.5
    tfs = loop_transfer_functions(kp, ki, g=g, c=c, gamma=0.0)
    # plant-input loop ((kp s + ki)(s + c) + g (p22 s + p12)) / (s^2 (s + c)); P from (16)
    K = np.array([[0.0, -1.0], [ki, kp]])
    import scipy.linalg

    P = scipy.linalg.solve_continuous_lyapunov(K.T, np.eye(2))
    s = 0.7j
    want = ((kp * s + ki) * (s + c) + g * (P[1, 1] * s + P[0, 1])) / (s**2 * (s + c))
    np.testing.assert_allclose(tfs["plant_input"](s), want, rtol=1e-12)


@pytest.fixture(scope="module")
def report():
    from hafc_jax.cli._linearize import linearize_report

    return linearize_report(4, 100.0, 1000.0)


def test_mat_round_trip_through_scipy_io(report, tmp_path, capsys):
    out = tmp_path / "lin.mat"
    assert main(["linearize", "--format", "mat", "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    m = sio.loadmat(out)
    for block, short in (("longitudinal", "lon"), ("lateral", "lat"), ("full", "full")):
        for k in ("A", "B", "C", "D"):
            np.testing.assert_array_equal(m[f"{short}_{k}"], np.asarray(report[block][k]))
        names = [str(x[0][0]) if x[0].size else "" for x in m[f"{short}_states"]]
        assert names == report[block]["states"]
    np.testing.assert_array_equal(m["rate_A1"], np.asarray(report["rate_form"]["A1"]))
    np.testing.assert_array_equal(m["rate_B"], np.asarray(report["rate_form"]["B"]))
    assert float(m["trim"]["alpha_deg"][0, 0][0, 0]) == report["trim"]["alpha_deg"]
    assert float(m["damage_case"][0, 0]) == 4.0


def test_statespace_of_the_report_and_its_cli(report, capsys):
    from hafc_jax.export import statespace

    ss = statespace(report, "lateral")
    assert ss.state_labels == ["beta_rad", "p_radps", "r_radps", "phi_rad"]
    assert ss.input_labels == ["aileron_deg", "rudder_deg"]
    np.testing.assert_array_equal(ss.A, np.asarray(report["lateral"]["A"]))
    # DC gain from python-control equals -C A^-1 B from NumPy
    A, B = np.asarray(report["longitudinal"]["A"]), np.asarray(report["longitudinal"]["B"])
    np.testing.assert_allclose(
        control.dcgain(statespace(report, "longitudinal")).ravel(),
        (-np.linalg.solve(A, B)).ravel(),
        rtol=1e-10,
        atol=1e-15,  # q's DC gain is 0 (theta integrates q): roundoff ~1e-17 there
    )
    assert main(["linearize", "--format", "python-control"]) == 0
    text = capsys.readouterr().out
    assert "# longitudinal" in text and "StateSpace" in text


def test_json_labels_units_and_the_trim_once(report):
    assert "alpha_deg" not in report and "alpha_deg" in report["trim"]
    rf = report["rate_form"]
    assert rf["units"]["B"].startswith("rad/s^2 per rad")
    assert report["longitudinal"]["units"]["inputs"] == "deg"
    np.testing.assert_array_equal(report["full"]["C"], np.eye(8))
    json.dumps(report)  # plain numbers only


def test_missing_optional_packages_are_one_line_errors(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "scipy.io", None)
    assert main(["linearize", "--format", "mat", "-o", str(tmp_path / "x.mat")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "scipy is not installed" in err
    monkeypatch.setitem(sys.modules, "control", None)
    assert main(["linearize", "--format", "python-control"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "python-control is not installed" in err


def test_help_shows_the_study_point_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["linearize", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 4)" in text and "(default: 100)" in text and "(default: 1000)" in text
