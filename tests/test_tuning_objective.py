"""The divergence-aware objective (no simulation), the tune spec, the tuner on the linear plant
(HDF5 stream, bounds, multipliers, plot) and `hafc grad --json`."""

import json
import re
from types import SimpleNamespace

import numpy as np
import pytest

from hafc_jax.tuning import Objective, objective_value
from hafc_jax.tuning.spec import TuneSpecError, parse_tune_spec


def _metrics(status, tf, ise_q=1e-3, barrier=0.0):
    return SimpleNamespace(
        ise=np.array([0.0, ise_q, 0.0]), status=np.int32(status), failure_time_s=tf,
        bound_barrier=barrier, elevator_energy=0.0, hf_fraction=0.0,
    )  # fmt: skip


def test_objective_is_monotone_in_how_early_and_how_far_a_run_fails():
    o = Objective()
    ok = float(objective_value(o, _metrics(0, np.inf), 10.0))
    assert ok == pytest.approx(1e-3)
    late = float(objective_value(o, _metrics(1, 8.0, ise_q=1e-3), 10.0))
    early = float(objective_value(o, _metrics(1, 2.0, ise_q=1e-4), 10.0))
    assert late == pytest.approx(1e-3 + 0.2)  # the remaining horizon times the penalty
    assert early == pytest.approx(1e-4 + 0.8)
    assert ok < late < early  # a smaller frozen ISE does not make an earlier failure better
    pressed = float(objective_value(o, _metrics(1, 2.0, ise_q=1e-4, barrier=0.3), 10.0))
    assert pressed == pytest.approx(early + 0.3)
    nonfinite = float(objective_value(o, _metrics(2, 2.0, ise_q=1e-4), 10.0))
    assert nonfinite == pytest.approx(early)
    trim_failed = float(objective_value(o, _metrics(3, np.inf, ise_q=0.0), 10.0))
    assert trim_failed == 0.0  # not a divergence: the tuner never sees one (fixed condition)


LINEAR_SPEC = """
name = "t_linear"
base = "{base}"
[overrides]
duration_s = 1.5
doublet_start_s = 0.2
doublet_half_period_s = 0.5
pe_window_s = [0.2, 1.5]
[tune]
method = "augmented_lagrangian"
steps = 3
learning_rate = 0.1
check_iterations = 0
[tune.parameters]
gamma = {{bounds = [10.0, 1e4], coords = "log", start = [100.0, 5000.0]}}
mu = {{bounds = [0.0, 0.05], coords = "linear", start = [0.0, 0.05]}}
[tune.constraints]
min_delay_margin_s = 0.05
"""


@pytest.fixture(scope="module")
def linear_spec_path(tmp_path_factory):
    from pathlib import Path

    base = Path(__file__).resolve().parents[1] / "configs" / "linear_damaged_wing.toml"
    p = tmp_path_factory.mktemp("tune") / "t.toml"
    p.write_text(LINEAR_SPEC.format(base=base))
    return p


def test_spec_errors():
    good = LINEAR_SPEC.format(base="configs/linear_damaged_wing.toml")
    assert parse_tune_spec(good).names == ("gamma", "mu")
    for bad, msg in (
        (good.replace('coords = "log", start', 'coords = "log", start').replace("[10.0", "[0.0"),
         "log coordinates"),
        (good.replace("min_delay_margin_s", "min_margin"), "unknown constraint"),
        (good.replace("steps = 3", 'optimizer = "nope"'), "optax"),
        (good.replace("gamma = {", "gamma_x = {"), "unknown run parameter"),
        (good.replace("[100.0, 5000.0]", "[100.0, 5e5]"), "outside the bounds"),
        # issue 22: pydantic's raw "Extra inputs are not permitted", with no suggestion
        (good.replace("steps = 3", "step = 3"),
         r"unknown key 'tune.step' \(did you mean 'steps'\?\); \[tune\] takes: .*steps"),
    ):  # fmt: skip
        with pytest.raises(TuneSpecError, match=msg):
            parse_tune_spec(bad)


def test_a_horizon_too_short_for_the_check_is_refused_before_any_run(
    linear_spec_path, tmp_path, capsys, monkeypatch
):
    """The final check (and verify) bisect the delay on the doublet's end + 4.5 s: on this 1.5 s
    spec `hafc tune` says so in one line, exit 2, before tuning (it said it after the search, or
    raised numpy's ValueError) and leaves nothing behind."""
    from hafc_jax.cli.main import main
    from hafc_jax.tuning import tuner

    def no_run(*a, **k):
        raise AssertionError("tuned before refusing")

    monkeypatch.setattr(tuner, "tune", no_run)
    text = linear_spec_path.read_text()
    final = tmp_path / "final.toml"  # the final check, at its default check_iterations
    final.write_text(text.replace("check_iterations = 0\n", ""))
    verify = tmp_path / "verify.toml"  # verify rounds, whatever --no-check says
    verify.write_text(text.replace("check_iterations = 0", "verify = 2"))
    out = tmp_path / "new" / "t.h5"
    for argv in (["tune", str(final)], ["tune", str(verify), "--no-check"]):
        assert main([*argv, "-o", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "needs duration_s >= doublet end + 4.5 s (5.7 s)" in err[0]
        assert not out.parent.exists()


def test_tuner_streams_iterates_respects_bounds_and_plots(linear_spec_path, tmp_path, capsys):
    from hafc_jax.cli.main import main
    from hafc_jax.io.tune_store import read_tune

    out = tmp_path / "t.h5"
    assert main(["tune", str(linear_spec_path), "-o", str(out)]) == 0  # with its progress bar
    bar = capsys.readouterr().err
    d = read_tune(out)
    it = d["iterates"]
    assert it["x"].shape == (4, 2, 2) and it["objective"].shape == (4, 2)
    p = it["params"]
    assert np.all((p[..., 0] >= 10.0 - 1e-9) & (p[..., 0] <= 1e4 + 1e-9))
    assert np.all((p[..., 1] >= 0.0) & (p[..., 1] <= 0.05))
    assert np.all(it["multipliers"] >= 0)
    # the violation is the normalised constraint of the stored quantity
    dm = it["quantities"][..., d["quantities"].index("delay_margin_s")]
    np.testing.assert_allclose(it["violation"][..., 0], 1.0 - dm / 0.05, rtol=1e-12)
    feas = (it["status"] == 0) & (it["violation"][..., 0] <= 0)
    np.testing.assert_array_equal(it["feasible"].astype(bool), feas)
    best = d["best"]
    J = np.where(feas, it["objective"], np.inf)
    assert best["objective"] == pytest.approx(float(J.min()))
    # issue 22: the bar ended at another "best" than the result's (the last iterate's best)
    shown = re.findall(r"best=([^,\]\s]+)", bar)
    assert shown and shown[-1] == f"{best['objective']:.4g}"
    shown = [float(b) for b in shown if b[:1].isdigit()]
    running = np.minimum.accumulate(np.where(feas, it["objective"], np.inf).min(axis=1))
    assert len(shown) >= 1 and set(shown) <= {float(f"{j:.4g}") for j in running}
    png = tmp_path / "t.png"
    assert main(["plot", str(out), "-o", str(png)]) == 0 and png.stat().st_size > 10_000
    # where the time went: one entry per gradient call (an iterate each), the parts within the
    # process's age (this test's process is older than the command: an upper bound only)
    tm = d["timings"]
    assert len(tm["calls_s"]) == it["x"].shape[0] and min(tm["calls_s"]) > 0
    parts = tm["scan_s"] + sum(tm["calls_s"]) + sum(tm["verify_s"]) + tm.get("check_s", 0.0)
    assert tm["process_s"] is None or parts < tm["process_s"]


def test_the_bars_best_is_the_best_yet_under_the_limits_in_use():
    # issue 22: the bar showed each iterate's own best (here 2e-4 after 1e-4 was found), and
    # after a raised limit it kept iterates the raise made infeasible
    from hafc_jax.tuning.tuner import _best_yet

    spec = parse_tune_spec(LINEAR_SPEC.format(base="configs/linear_damaged_wing.toml"))

    def row(j, dm):  # one start: J and the predicted delay margin
        return {"feasible": np.array([dm >= 0.05]), "quantities": np.array([[j, dm]]),
                "status": np.array([0]), "objective": np.array([j]),
                "params": np.array([[100.0, 0.0]])}  # fmt: skip

    rows = [row(3e-4, 0.06), row(1e-4, 0.051), row(2e-4, 0.06)]
    assert _best_yet(spec, rows, {"min_delay_margin_s": 0.05}) == 1e-4
    assert _best_yet(spec, rows, {"min_delay_margin_s": 0.0525}) == 2e-4  # 1e-4's 51 ms fails
    assert _best_yet(spec, rows, {"min_delay_margin_s": 0.07}) == np.inf


def test_the_bars_last_words_name_the_answer_and_a_limit_verification_moved():
    from hafc_jax.tuning.tuner import _final_postfix

    spec = {"min_delay_margin_s": 0.05, "max_hf_fraction": 0.2}
    moved = _final_postfix({"objective": 1.13e-4}, {**spec, "min_delay_margin_s": 0.0525}, spec)
    assert moved == {"best": "0.000113",
                     "min_delay_margin_s": "0.0525 in use (the spec's 0.05)"}  # fmt: skip
    assert _final_postfix(None, spec, spec) == {"best": "none feasible"}


def test_hafc_grad_json(linear_spec_path, capsys):
    from hafc_jax.cli.main import main

    assert main(["grad", str(linear_spec_path), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["mode"] == "forward" and len(res["points"]) == 2
    pt = res["points"][0]
    assert set(pt["gradient"]) == {"objective", "delay_margin_s"}
    assert set(pt["gradient"]["objective"]) == {"d/dln gamma", "d/dmu"}


def test_sqp_lands_on_the_active_constraint_at_a_kkt_point(linear_spec_path, tmp_path):
    """The SQP tuner (the default method) from the same two starts: its best feasible point
    lies on the delay-margin constraint (predicted margin within 1% above the limit) and is a
    KKT point there: the objective's gradient is parallel to the margin's, both by central
    differences of forward runs analysed by the NumPy path (``grid_values``), not by the
    gradient function the tuner used. The verification run at the constraint's delay agrees
    """
    from hafc_jax.tuning.spec import load_tune_spec
    from hafc_jax.tuning.tuner import check, grid_values, tune

    text = linear_spec_path.read_text().replace('method = "augmented_lagrangian"\n', "")
    text = text.replace("steps = 3", "steps = 12").replace(
        "[0.0, 0.05], coords", "[0.0, 0.5], coords"
    )
    p = tmp_path / "sqp.toml"
    p.write_text(text)
    spec = load_tune_spec(p)
    assert spec.tune.method == "sqp"
    res = tune(spec, progress=False)
    best = res["best"]
    it = res["history"]
    assert it["x"].shape[0] <= 13 and it["x"].shape[1:] == (2, 2)
    assert np.all((it["params"][..., 1] >= 0.0) & (it["params"][..., 1] <= 0.5))
    dm = best["quantities"]["delay_margin_s"]
    assert res["limits"]["min_delay_margin_s"] <= dm <= 1.01 * res["limits"]["min_delay_margin_s"]
    # KKT: grad J parallel to grad DM, by central differences (ln gamma, mu) of forward runs
    g0, mu0 = best["params"]["gamma"], best["params"]["mu"]
    h = 1e-4
    pts = {"gamma": np.array([g0 * np.exp(h), g0 * np.exp(-h), g0, g0]),
           "mu": np.array([mu0, mu0, mu0 + h, mu0 - h])}  # fmt: skip
    r = grid_values(spec, pts, chunk=1)  # batch 1: the compile check() uses, shared
    dj = np.array([r["objective"][0] - r["objective"][1], r["objective"][2] - r["objective"][3]])
    dd = np.array([r["delay_margin_s"][0] - r["delay_margin_s"][1],
                   r["delay_margin_s"][2] - r["delay_margin_s"][3]])  # fmt: skip
    nu = dj[0] / dd[0]  # from the ln gamma component of grad J = nu grad DM
    assert nu > 0  # J rises where the margin does: the constraint is what holds the answer
    # first-order optimality on the constraint: in box units (the whole box = 1) the gradient
    # of ln J is normal to the margin's level set to within 1% of its length (the broken stop
    # of a first version stopped at 3.6%)
    width = np.array([np.log(1e4 / 10.0), 0.5])
    gj = dj / (2 * h) * width / best["objective"]
    gd = dd / (2 * h) * width
    tangent = np.array([-gd[1], gd[0]]) / np.linalg.norm(gd)
    assert abs(gj @ tangent) < 1e-2 * np.linalg.norm(gj), (gj, gd, best)
    chk = check(spec, best["params"], iterations=0)  # the NumPy analysis of a fresh run
    assert chk["feasible_by_analysis"]
    assert chk["delay_margin_s"] == pytest.approx(dm, rel=1e-9)


def test_grad_evaluates_the_scans_starts_as_tune_does(linear_spec_path, tmp_path, capsys):
    # issue 22: `hafc grad` with the documented spec (`scan = 6`) evaluated random points,
    # not the scan's starts that `tune` uses
    import json

    from hafc_jax.cli.main import main
    from hafc_jax.tuning.gradient import to_params
    from hafc_jax.tuning.spec import load_tune_spec
    from hafc_jax.tuning.tuner import scan_starts

    text = linear_spec_path.read_text()
    text = text.replace(", start = [100.0, 5000.0]", "").replace(", start = [0.0, 0.05]", "")
    spec_path = linear_spec_path.parent / "scan.toml"
    spec_path.write_text(text.replace("steps = 3", "steps = 3\nscan = 2\nstarts = 2"))
    assert main(["grad", str(spec_path), "--json"]) == 0
    points = json.loads(capsys.readouterr().out)["points"]
    spec = load_tune_spec(spec_path)
    want = np.asarray(to_params(scan_starts(spec)[0], spec.coords))
    got = np.array([[p["params"][n] for n in spec.names] for p in points])
    np.testing.assert_allclose(got, want, rtol=1e-12)
