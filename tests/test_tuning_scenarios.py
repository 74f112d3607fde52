"""Tuning over a scenario set (issue 19 item 2, tuning/scenarios.py): the reductions against
their closed forms and central differences, a one-scenario set against the plain tune, the
reduced gradient against central differences of forward runs, constraints at every scenario,
a scenario that does not trim, and the answer checked by simulation at every scenario."""

import numpy as np
import pytest

from hafc_jax.tuning.scenarios import reduction_weights
from hafc_jax.tuning.spec import TuneSpecError, parse_tune_spec

SPEC = """
name = "t_robust"
base = "{base}"
[overrides]
duration_s = 1.5
doublet_start_s = 0.2
doublet_half_period_s = 0.5
pe_window_s = [0.2, 1.5]
[tune]
steps = 3
check_iterations = 0
reduce = "{reduce}"
[tune.parameters]
gamma = {{bounds = [10.0, 1e4], coords = "log", start = [100.0, 5000.0]}}
mu = {{bounds = [0.0, 0.5], coords = "linear", start = [0.0, 0.05]}}
[tune.constraints]
min_delay_margin_s = 0.05
{scenarios}
"""
FOUR = "[scenarios]\ndamage_case = [0, 4]\neas_kt = [90.0, 110.0]"


def _spec(tmp_path, scenarios=FOUR, reduce="mean", name="s.toml", **subs):
    from pathlib import Path

    from hafc_jax.tuning.spec import load_tune_spec

    base = Path(__file__).resolve().parents[1] / "configs" / "linear_damaged_wing.toml"
    text = SPEC.format(base=base, reduce=reduce, scenarios=scenarios)
    for a, b in subs.items():
        text = text.replace(a, b)
    p = tmp_path / name
    p.write_text(text)
    return load_tune_spec(p)


# --- the reductions, no simulation -------------------------------------------------------------

RNG = np.random.default_rng(19)
J = np.exp(RNG.normal(-8.0, 1.5, size=(6, 5)))  # six starts, five scenarios, spanning decades
W = np.array([0.1, 0.3, 0.2, 0.25, 0.15])


def test_mean_max_and_softmax_against_their_closed_forms():
    R, _ = reduction_weights(J, W, "mean")
    np.testing.assert_allclose(R, [np.average(j, weights=W) for j in J], rtol=1e-14)
    R, d = reduction_weights(J, W, "max")
    np.testing.assert_array_equal(R, J.max(-1))
    np.testing.assert_array_equal(d.argmax(-1), J.argmax(-1))
    for T in (1.0, 0.25, 0.05):  # the weighted power mean of exponent 1/T
        R, _ = reduction_weights(J, W, "softmax", temperature=T)
        want = np.sum(W * J ** (1 / T), -1) ** T
        np.testing.assert_allclose(R, want, rtol=1e-11)
    T = 1e-3  # -> the max as T -> 0: max >= R >= w_worst^T max
    R, _ = reduction_weights(J, W, "softmax", temperature=T)
    assert np.all(R <= J.max(-1) * (1 + 1e-12)) and np.all(R >= J.max(-1) * W.min() ** T)


def test_cvar_is_the_mean_of_the_worst_tail():
    eq = np.full(5, 0.2)
    s = np.sort(J, -1)[:, ::-1]
    R, _ = reduction_weights(J, eq, "cvar", level=0.6)  # the worst 40%: two scenarios
    np.testing.assert_allclose(R, s[:, :2].mean(-1), rtol=1e-12)
    R, _ = reduction_weights(J, eq, "cvar", level=0.7)  # 30%: the worst and half the next
    np.testing.assert_allclose(R, (s[:, 0] + 0.5 * s[:, 1]) / 1.5, rtol=1e-12)
    np.testing.assert_allclose(reduction_weights(J, eq, "cvar", level=0.0)[0], J.mean(-1))
    np.testing.assert_array_equal(reduction_weights(J, eq, "cvar", level=1.0)[0], J.max(-1))
    # weights: the empirical distribution with each scenario repeated by its weight (in 20ths)
    reps = (W * 20).astype(int)
    R, _ = reduction_weights(J, W, "cvar", level=0.75)
    want = [np.sort(np.repeat(j, reps))[::-1][:5].mean() for j in J]
    np.testing.assert_allclose(R, want, rtol=1e-12)


@pytest.mark.parametrize("how", ["mean", "softmax", "cvar", "max"])
def test_each_reduction_derivative_against_central_differences(how):
    R, d = reduction_weights(J, W, how, temperature=0.2, level=0.7)
    h = 1e-6
    for s in range(J.shape[1]):
        e = np.zeros_like(J)
        e[:, s] = h * J[:, s]
        up = reduction_weights(J + e, W, how, temperature=0.2, level=0.7)[0]
        dn = reduction_weights(J - e, W, how, temperature=0.2, level=0.7)[0]
        fd = (up - dn) / (2 * h)  # rounding: 1e-16 R / h
        np.testing.assert_allclose(d[:, s] * J[:, s], fd, rtol=1e-6, atol=1e-8 * R.max())


def test_scenario_spec_errors(tmp_path):
    from pathlib import Path

    base = Path(__file__).resolve().parents[1] / "configs" / "linear_damaged_wing.toml"
    good = SPEC.format(base=base, reduce="mean", scenarios=FOUR)
    assert parse_tune_spec(good).scenarios.size == 4
    for bad, msg in (
        (good.replace('reduce = "mean"', 'reduce = "median"'), "reduce"),
        (good.replace('reduce = "mean"', "temperature = 0.0"), "temperature > 0"),
        (good.replace('reduce = "mean"', "cvar_level = 1.5"), "cvar_level"),
        (good.replace("damage_case = [0, 4]", "mu = [0.0, 0.1]"), "scenarios.mu is also tuned"),
        (good.replace("damage_case = [0, 4]", "damage_case = [0, 0]"), "appears twice"),
        (good.replace("damage_case = [0, 4]", "damage_case = [0, 11]"), "damage_case"),
    ):  # fmt: skip
        with pytest.raises(TuneSpecError, match=msg):
            parse_tune_spec(bad)


# --- the tuner with scenarios (the linear plant, 1.5 s) ----------------------------------------


def test_one_scenario_equal_to_the_base_is_the_plain_tune(tmp_path):
    """A set holding only the config's own condition (damage case 4, its speed) reduces to that
    run: the same iterates, bit for bit, as the spec without a set."""
    from hafc_jax.tuning.tuner import config_of, tune

    plain = _spec(tmp_path, scenarios="", name="plain.toml")
    one = _spec(tmp_path, f"[scenarios]\ndamage_case = [4]\neas_kt = [{config_of(plain).eas_kt}]")
    a, b = tune(plain, progress=False)["history"], tune(one, progress=False)["history"]
    for k in ("x", "objective", "quantities", "violation", "status", "feasible"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    np.testing.assert_array_equal(b["scenario_quantities"][:, :, 0, :], a["quantities"])


def test_robust_gradient_against_central_differences_of_forward_runs(tmp_path):
    """The tuner's reduced objective and its Jacobian (one batched gradient call over starts x
    scenarios, reduced by the weights) against the five-point central differences of the same
    reduction of forward runs analysed by the NumPy path (``grid_values`` with the scenarios)."""
    import jax.numpy as jnp

    from hafc_jax.closed_loop import structure
    from hafc_jax.tuning.gradient import gradient_function
    from hafc_jax.tuning.tuner import (
        _run_batch,
        config_of,
        grid_values,
        reduce_scenarios,
        scenarios_of,
    )

    spec = _spec(tmp_path, reduce="softmax")
    cfg, scen = config_of(spec), scenarios_of(spec)
    x0 = np.array([[np.log(800.0), 0.1]])
    fn = gradient_function(structure(cfg), spec.names, spec.coords, spec.quantities(),
                           spec.objective(), "auto", True)  # fmt: skip
    run, tables, vectors, cn = _run_batch(spec, cfg, scen.size, scen.overrides(1))
    vals, jac, met = fn(jnp.asarray(np.repeat(x0, scen.size, 0)), run, tables, vectors, cn)
    worst, dJ, *_ = reduce_scenarios(spec, scen, np.asarray(vals), np.asarray(jac),
                                      np.asarray(met.status))  # fmt: skip
    h = 2e-3
    steps = np.array([-2, -1, 1, 2]) * h
    pts = np.repeat(x0, 8, 0)
    pts[:4, 0] += steps
    pts[4:, 1] += steps
    r = grid_values(spec, {"gamma": np.exp(pts[:, 0]), "mu": pts[:, 1]}, chunk=8, scen=scen)
    assert np.all(r["status"] == 0)
    fd = [(r["objective"][k] - 8 * r["objective"][k + 1] + 8 * r["objective"][k + 2]
           - r["objective"][k + 3]) / (12 * h) for k in (0, 4)]  # fmt: skip
    np.testing.assert_allclose(dJ[0], fd, rtol=1e-5)
    centre = grid_values(spec, {"gamma": np.array([800.0]), "mu": np.array([0.1])}, 1, scen)
    np.testing.assert_allclose(worst[0, 0], centre["objective"][0], rtol=1e-10)
    np.testing.assert_allclose(worst[0, 1], centre["delay_margin_s"][0], rtol=1e-10)


def test_constraints_hold_at_every_scenario_and_the_file_keeps_them(tmp_path):
    """Each constraint is a column per scenario (constraint-major); an iterate is feasible only
    where every scenario's predicted margin holds; the objective is the reduction (here the
    max) of the scenarios' objectives; the file keeps every scenario."""
    from hafc_jax.cli.main import main
    from hafc_jax.io.tune_store import read_tune

    spec = _spec(tmp_path, reduce="max")
    out = tmp_path / "r.h5"
    assert main(["tune", str(tmp_path / "s.toml"), "-o", str(out), "--no-progress"]) == 0
    d = read_tune(out)
    it = d["iterates"]
    sq = it["scenario_quantities"]
    assert sq.shape == (4, 2, 4, 2) and d["scenarios"][2] == "damage_case=4, eas_kt=90"
    dm = sq[..., spec.quantities().index("delay_margin_s")]
    np.testing.assert_allclose(it["violation"], 1.0 - dm / 0.05, rtol=1e-12)
    feas = np.all(it["scenario_status"] == 0, -1) & np.all(dm >= 0.05, -1)
    np.testing.assert_array_equal(it["feasible"].astype(bool), feas)
    np.testing.assert_array_equal(it["objective"], sq[..., 0].max(-1))
    np.testing.assert_array_equal(it["quantities"][..., 1], dm.min(-1))
    best = d["best"]
    assert best["objective"] == pytest.approx(float(np.where(feas, it["objective"], np.inf).min()))
    assert [r["scenario"] for r in best["scenarios"]] == d["scenarios"]
    assert min(r["delay_margin_s"] for r in best["scenarios"]) >= 0.05
    # its plot: a panel with the answer at every scenario (a bar each, at that scenario's J)
    from hafc_jax.plotting.tuning import tune_figure

    panel = tune_figure(d).axes[-2]  # the bars; the margin markers on its twin, last
    heights = [b.get_height() for b in panel.patches]
    np.testing.assert_allclose(heights, [r["objective"] for r in best["scenarios"]], rtol=1e-12)
    assert main(["plot", str(out), "-o", str(tmp_path / "r.png")]) == 0


def test_a_scenario_that_does_not_trim_is_named_and_left_out(tmp_path, capsys):
    from hafc_jax.cli.main import main
    from hafc_jax.io.tune_store import read_tune

    _spec(tmp_path, "[scenarios]\neas_kt = [100.0, 300.0]")
    out = tmp_path / "x.h5"
    assert main(["tune", str(tmp_path / "s.toml"), "-o", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "hafc tune: scenario eas_kt=300 does not trim: left out" in err
    d = read_tune(out)
    assert d["excluded"] == ["eas_kt=300"] and d["scenarios"] == ["eas_kt=100"]
    assert d["iterates"]["scenario_quantities"].shape[2] == 1
    _spec(tmp_path, "[scenarios]\neas_kt = [300.0, 320.0]")
    assert main(["tune", str(tmp_path / "s.toml"), "-o", str(tmp_path / "y.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no scenario of the set trims" in err[0]
    assert not (tmp_path / "y.h5").exists()


def test_the_verified_answer_is_stable_at_the_limit_in_every_scenario(tmp_path):
    """With ``verify`` the answer is feasible by the analysis at every scenario and stable in
    simulation at the constraint's delay at every scenario (the checks run one batch over the
    scenarios); a 6 s horizon, the divergence test's two windows."""
    from hafc_jax.tuning.tuner import (
        check,
        scenarios_of,
        stable_at_delays,
        stable_up_to_delays,
        tune,
    )

    spec = _spec(tmp_path, reduce="softmax", **{
        "duration_s = 1.5": "duration_s = 6.0", "steps = 3": "steps = 40\npatience = 4\nverify = 4",
    })  # fmt: skip
    res = tune(spec, progress=False)
    best = res["best"]
    assert best is not None and best.get("verified_stable_at_min_delay")
    scen = scenarios_of(spec)
    chk = check(spec, best["params"], iterations=0, scen=scen)
    assert chk["feasible_by_analysis"]
    assert all(r["feasible_by_analysis"] for r in chk["scenarios"])
    assert all(r["delay_margin_s"] >= res["limits"]["min_delay_margin_s"] for r in chk["scenarios"])
    assert stable_at_delays(spec, best["params"], 0.05, scen).all()
    assert stable_up_to_delays(spec, best["params"], 0.05, scen).all()  # and below the limit


def test_verify_scans_the_delays_up_to_the_limit(tmp_path, monkeypatch):
    """Issue 19 item 5: ``verify`` checks every scenario at ``VERIFY_SCAN`` delays up to the
    constraint's (one batch), not at the limit alone. The divergence test is replaced by a known
    unstable band, 15-25 ms in damage case 4 only, stable at the 50 ms limit: the round fails and
    names exactly case 4's scenarios."""
    from hafc_jax.closed_loop import divergence
    from hafc_jax.tuning import tuner

    calls = []

    def diverges_at(cfg, rows, delays, axes=(1,)):
        d = np.asarray(delays, np.float64)
        calls.append(d)
        case = np.array([r["damage_case"] for r in rows])
        return (case == 4) & (d > 0.015) & (d < 0.025)

    monkeypatch.setattr(divergence, "diverges_at", diverges_at)
    monkeypatch.setattr(tuner, "check_horizon", lambda cfg: cfg)  # no run: the file's horizon
    spec = _spec(tmp_path, **{"steps = 3": "steps = 3\nverify = 1"})
    res = tuner.tune(spec, progress=False)
    scen = tuner.scenarios_of(spec)
    case4 = [scen.labels[k] for k in range(scen.size) if scen.row(k)["damage_case"] == 4]
    (r,) = res["verify_rounds"]
    assert not r["stable"] and r["unstable"] == case4 and len(case4) == 2
    assert calls[0].size == scen.size * tuner.VERIFY_SCAN  # one batch
    assert calls[0].max() == pytest.approx(0.05) and calls[0].min() == pytest.approx(0.005)
    assert not res["best"]["verified_stable_at_min_delay"]


def test_every_law_of_the_comparison_has_a_predicted_margin_to_hold():
    """The law table's cases (studies/laws.py) parse, and each one's laws have a bounded
    linear analysis: the predicted margin the requirement needs (no simulation)."""
    from hafc_jax.cli.main import main
    from hafc_jax.closed_loop import structure
    from hafc_jax.studies.laws import CASES, spec_of
    from hafc_jax.tuning.objective import law_of
    from hafc_jax.tuning.tuner import config_of

    for case in CASES:
        spec = spec_of(case)
        assert spec.scenarios.size == 12 and len(spec.names) >= 4, case
        assert law_of(structure(config_of(spec))) is not None, case
    assert main(["study", "laws", "--laws", "direct,nope"]) == 2


def test_the_tuner_verifies_by_default_where_the_horizon_allows(tmp_path):
    """Issue 19 item 5: a spec that does not set ``verify`` gets 3 checks by simulation on a
    horizon that holds the divergence test's windows, and on a shorter one none with a note
    that says why; a spec's own number is kept (no simulation)."""
    from hafc_jax.tuning.tuner import DEFAULT_VERIFY, verify_rounds

    short = _spec(tmp_path, name="short.toml")  # 1.5 s
    n, note = verify_rounds(short)
    assert n == 0 and "not verified by simulation" in note and "doublet end + 4.5 s" in note
    long = _spec(tmp_path, name="long.toml", **{"duration_s = 1.5": "duration_s = 6.0"})
    assert verify_rounds(long) == (DEFAULT_VERIFY, "") and DEFAULT_VERIFY == 3
    off = _spec(tmp_path, name="off.toml", **{"duration_s = 1.5": "duration_s = 6.0",
                                              "steps = 3": "steps = 3\nverify = 0"})  # fmt: skip
    assert verify_rounds(off) == (0, "")


def test_hafc_grad_gives_the_tuners_first_iterate_over_the_scenarios(tmp_path, capsys):
    """``hafc grad`` on a scenario spec: each start's reduced objective and worst margin are the
    tuner's first iterate (the same rows, another entry point), and its per-scenario values
    reduce to them in NumPy."""
    import json

    from hafc_jax.cli.main import main
    from hafc_jax.tuning.tuner import tune

    spec = _spec(tmp_path, reduce="cvar")
    assert main(["grad", str(tmp_path / "s.toml"), "--json"]) == 0
    points = json.loads(capsys.readouterr().out)["points"]
    first = tune(spec.model_copy(update={"tune": spec.tune.model_copy(update={"steps": 0})}),
                 progress=False)["history"]  # fmt: skip
    for k, pt in enumerate(points):
        per = [s["values"] for s in pt["scenarios"]]
        assert len(per) == 4
        np.testing.assert_allclose(pt["values"]["objective"], first["objective"][0, k],
                                   rtol=1e-12)  # fmt: skip
        J = np.array([[s["objective"] for s in per]])
        want = reduction_weights(J, np.full(4, 0.25), "cvar", level=0.8)[0][0]
        np.testing.assert_allclose(pt["values"]["objective"], want, rtol=1e-12)
        dm = min(s["delay_margin_s"] for s in per)
        assert pt["values"]["delay_margin_s"] == dm


def test_the_shipped_tune_specs_parse_from_anywhere(tmp_path, monkeypatch):
    """``sweeps/tune/*.toml`` (kept out of ``sweeps/*.toml``, which ``hafc paper`` runs): each
    parses from another working directory, its base found above the spec's folder; the robust
    ones keep their scenario set, the one-scenario races (``race_*``) have none."""
    from pathlib import Path

    from hafc_jax.tuning.spec import load_tune_spec

    specs = sorted((Path(__file__).resolve().parents[1] / "sweeps" / "tune").glob("*.toml"))
    assert specs
    monkeypatch.chdir(tmp_path)
    for p in specs:
        spec = load_tune_spec(p)
        assert Path(spec.base).is_file(), p
        assert (spec.scenarios is not None) == p.stem.startswith("robust"), p
