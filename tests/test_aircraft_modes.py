"""`hafc linearize`'s open-loop modes (issue 22): the eigenvalues are those of the full A it
prints (numpy's, independently), each mode's frequency, damping and time constant follow from
its eigenvalue, and on the undamaged GTM the five classical modes are found where flight
mechanics puts them: the short period faster than the phugoid, the roll subsidence faster
than the spiral, the short period and phugoid longitudinal and the Dutch roll lateral. With
the vertical tail off (damage case 2) there is no Dutch roll and the aircraft is directionally
unstable (a real root > 0), as its simulation diverges with no adaptation (issue 19)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hafc_jax.cli.main import main


@pytest.fixture(scope="module")
def reports():
    import contextlib
    import io

    out = {}
    for case in (0, 2):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main(["linearize", "--damage", str(case), "--json"]) == 0
        out[case] = json.loads(buf.getvalue())
    return out


def test_the_modes_are_the_eigenvalues_of_the_printed_A(reports):
    for rep in reports.values():
        lam = np.linalg.eigvals(np.array(rep["full"]["A"]))
        upper = sorted((complex(x) for x in lam if x.imag >= -1e-9), key=lambda s: (s.real, s.imag))
        got = sorted((complex(*m["eigenvalue"]) for m in rep["modes"]),
                     key=lambda s: (s.real, s.imag))  # fmt: skip
        np.testing.assert_allclose(got, upper, rtol=1e-9, atol=1e-12)
        for m in rep["modes"]:
            s = complex(*m["eigenvalue"])
            assert m["frequency_radps"] == pytest.approx(abs(s))
            assert m["damping"] == pytest.approx(-s.real / abs(s))
            assert m["time_constant_s"] == pytest.approx(-1 / s.real)


def test_the_undamaged_gtm_has_the_five_classical_modes(reports):
    by = {m["name"]: m for m in reports[0]["modes"]}
    assert set(by) == {"short period", "phugoid", "Dutch roll", "roll subsidence", "spiral"}
    assert by["short period"]["frequency_radps"] > 10 * by["phugoid"]["frequency_radps"]
    assert by["roll subsidence"]["time_constant_s"] < by["spiral"]["time_constant_s"]
    assert by["short period"]["longitudinal_share"] > 0.9
    assert by["phugoid"]["longitudinal_share"] > 0.9
    assert by["Dutch roll"]["longitudinal_share"] < 0.1
    assert all(m["eigenvalue"][0] < 0 for m in by.values())  # stable open loop


def test_no_vertical_tail_no_dutch_roll_and_directionally_unstable(reports):
    names = [m["name"] for m in reports[2]["modes"]]
    assert "Dutch roll" not in names and "short period" in names
    assert any(m["eigenvalue"][0] > 0 and m["longitudinal_share"] < 0.5
               for m in reports[2]["modes"])  # fmt: skip
