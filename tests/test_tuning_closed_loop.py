"""The aircraft loop's delay margin as ``hafc tune``'s constraint (issue 20 item 2,
``predictor = "closed_loop"``; tuning/closed_loop.py, analysis/aircraft_delay.py):

- its sensitivity to the couplings (the implicit function theorem at the crossing) against
  central differences of the margin searched anew, on the damaged and undamaged GTM's loops;
- its gradient with respect to the learning rates (through the simulated PE levels and the
  chain rule) against central differences of forward runs (1e-5 relative);
- its value against ``aircraft_margins.analyse`` of the loop ``hafc analyze`` builds;
- the tuner with it: its answer meets the constraint by that independent analysis;
- the spec's refusals (one line each)."""

import numpy as np
import pytest

from hafc_jax.analysis import Inputs, aircraft_delay, aircraft_margins, analyze
from hafc_jax.analysis.excitation import pe_levels
from hafc_jax.closed_loop import (
    default_params,
    linear_loop_numbers,
    load_config,
    loop_parts_of_runs,
    parts_of_numbers,
    simulate,
    stack_params,
)
from hafc_jax.tuning import evaluate
from hafc_jax.tuning.closed_loop import QUANTITY, AircraftMargin, traced_quantities
from hafc_jax.tuning.spec import TuneSpecError, parse_tune_spec

CONFIG = "configs/gtm_damaged_wing.toml"
SHORT = {"duration_s": 1.5, "doublet_start_s": 0.2, "doublet_half_period_s": 0.5,
         "pe_window_s": [0.2, 1.5], "direct": True, "indirect": "none"}  # fmt: skip
H = 1e-4
POINT = {"gamma": 2e3, "mu": 0.05}


def _loops():
    """Trimmed loops (no simulation) of damage cases 0, 4 and 5 at 80 and 130 kt, with
    couplings of the size the GTM's runs measure (g = Gamma alpha0, c = Gamma mu gamma_pe)."""
    cfg = load_config(CONFIG)
    rows = [dict(damage_case=d, eas_kt=v) for d in (0, 4, 5) for v in (80.0, 130.0)]
    rp = stack_params([default_params(cfg, **r) for r in rows])
    num = linear_loop_numbers(cfg, rp)
    rng = np.random.default_rng(20)
    gamma = np.exp(rng.uniform(np.log(300.0), np.log(4000.0), (len(rows), 1)))
    g = gamma * rng.uniform(0.3, 1.0, (len(rows), 3))
    c = gamma * rng.uniform(0.0, 0.3, (len(rows), 1)) * rng.uniform(0.05, 0.4, (len(rows), 3))
    return num, g, c


def test_sensitivity_against_central_differences_of_the_margin():
    num, g, c = _loops()

    def build(gg, cc):
        return parts_of_numbers(num, gg, cc)[0]

    tau, freq, dg, dc = aircraft_delay.delay_margin_sensitivity(build, g, c)
    assert np.all(np.isfinite(tau) & (tau > 0)), tau
    checked = 0
    for which, (x, d) in enumerate(((g, dg), (c, dc))):
        for axis in range(3):
            h = 1e-4 * np.maximum(np.abs(x[:, axis]), 1.0)
            up, down = x.copy(), x.copy()
            up[:, axis] += h
            down[:, axis] -= h
            pair = [(u, c) if which == 0 else (g, u) for u in (up, down)]
            t_up, t_down = (aircraft_delay.delay_margin(build(*p))[0] for p in pair)
            fd = (t_up - t_down) / (2 * h)
            big = np.abs(fd) > 1e-3 * np.abs(tau) / np.maximum(np.abs(x[:, axis]), 1.0)
            rel = np.abs(d[:, axis] - fd) / np.abs(fd)
            assert np.all(rel[big] <= 1e-5), (which, axis, d[:, axis], fd)
            assert np.all(np.abs(d[:, axis] - fd)[~big] <= 1e-5 * np.abs(fd).max() + 1e-12)
            checked += int(big.sum())
    assert checked >= 18  # most of the 36 partials are not negligible


def test_unstable_and_crossing_free_rows_are_flat():
    num, g, c = _loops()

    def build(gg, cc):
        return parts_of_numbers(num, gg, cc)[0]

    g_bad = g.copy()
    g_bad[0] *= 1e3  # a huge learning rate: the undelayed loop itself goes unstable
    tau, _, dg, dc = aircraft_delay.delay_margin_sensitivity(build, g_bad, c)
    air = aircraft_margins.analyse(build(g_bad, c))
    assert not air.closed_loop_stable[0] and tau[0] == 0.0
    assert np.all(dg[0] == 0) and np.all(dc[0] == 0)


@pytest.fixture(scope="module")
def gradient_batch():
    cfg = load_config(CONFIG, SHORT)
    names = list(POINT)
    rows = [dict(POINT)]
    for n in names:
        for sign in (1.0, -1.0):
            p = dict(POINT)
            p[n] = POINT[n] * np.exp(sign * H) if n == "gamma" else POINT[n] + sign * H
            rows.append(p)
    batch = {n: np.array([r[n] for r in rows]) for n in names}
    qs = ("objective", QUANTITY)
    res = evaluate(cfg, batch, coords={"mu": "linear"}, quantities=traced_quantities(qs))
    rp = stack_params([default_params(cfg, **r) for r in rows])
    vals, jac = AircraftMargin(cfg, rp).assemble(qs, np.asarray(res.values),
                                                 np.asarray(res.jacobian))  # fmt: skip
    return cfg, rows, vals, jac


def test_gradient_against_central_differences_of_forward_runs(gradient_batch):
    _, _, vals, jac = gradient_batch
    assert vals[0, 1] > 0.01  # a margin, not an unstable loop
    for i in range(2):
        fd = (vals[1 + 2 * i, 1] - vals[2 + 2 * i, 1]) / (2 * H)
        rel = abs(jac[0, 1, i] - fd) / abs(fd)
        assert rel <= 1e-5, (i, jac[0, 1, i], fd, rel)


def test_value_equals_the_loop_hafc_analyze_builds(gradient_batch):
    """The margin from the traced couplings equals ``aircraft_margins.analyse`` of the loop
    built from ``simulate``'s PE levels through the paper analysis' coupling (the path of
    ``hafc analyze``)."""
    cfg, rows, vals, _ = gradient_batch
    p = default_params(cfg, **rows[0])
    m = simulate(cfg, p).metrics
    pe = pe_levels(*(np.asarray(getattr(m, k))[None] for k in ("pe_alpha0", "pe_alpha1",
                                                             "pe_gamma")))  # fmt: skip
    an = analyze(Inputs(np.asarray(cfg.kp)[None], np.asarray(cfg.ki)[None], POINT["gamma"],
                        POINT["mu"], 0.0, 0.0, pe["alpha0"], pe["alpha1"], pe["gamma_pe"]),
                 "direct")  # fmt: skip
    parts, ok = loop_parts_of_runs(cfg, stack_params([p]), an.coupling.g, an.coupling.c)
    air = aircraft_margins.analyse(parts)
    assert ok[0] and air.closed_loop_stable[0]
    np.testing.assert_allclose(vals[0, 1], air.delay_margin_s[0], rtol=1e-9)


SPEC = """
name = "t_cl"
base = "{base}"
[overrides]
duration_s = 1.5
doublet_start_s = 0.2
doublet_half_period_s = 0.5
pe_window_s = [0.2, 1.5]
direct = true
indirect = "none"
[tune]
steps = 4
check_iterations = 0
verify = 0
predictor = "closed_loop"
[tune.parameters]
gamma = {{bounds = [10.0, 1e4], coords = "log", start = [300.0, 5000.0]}}
mu = {{bounds = [0.0, 0.5], coords = "linear", start = [0.05, 0.05]}}
[tune.constraints]
min_delay_margin_s = {limit}
"""


def _spec(limit="0.04", extra=""):
    from pathlib import Path

    base = Path(__file__).resolve().parents[1] / CONFIG
    return parse_tune_spec(SPEC.format(base=base, limit=limit) + extra)


def test_tuner_answer_meets_the_constraint_by_the_independent_analysis():
    from hafc_jax.tuning import tuner

    spec = _spec()
    assert spec.quantities() == ("objective", QUANTITY)
    res = tuner.tune(spec, progress=False)
    best = res["best"]
    assert best is not None
    cfg = tuner.config_of(spec)
    p = default_params(cfg, **best["params"])
    m = simulate(cfg, p).metrics
    assert int(m.status) == 0
    pe = pe_levels(*(np.asarray(getattr(m, k))[None] for k in ("pe_alpha0", "pe_alpha1",
                                                             "pe_gamma")))  # fmt: skip
    pr = best["params"]
    an = analyze(Inputs(np.asarray(cfg.kp)[None], np.asarray(cfg.ki)[None], pr["gamma"],
                        pr["mu"], 0.0, 0.0, pe["alpha0"], pe["alpha1"], pe["gamma_pe"]),
                 "direct")  # fmt: skip
    parts, _ = loop_parts_of_runs(cfg, stack_params([p]), an.coupling.g, an.coupling.c)
    air = aircraft_margins.analyse(parts)
    assert air.closed_loop_stable[0]
    assert air.delay_margin_s[0] >= 0.04 * (1 - 1e-6)
    np.testing.assert_allclose(best["quantities"][QUANTITY], air.delay_margin_s[0], rtol=1e-9)
    # the constraint was active: the starts at Gamma = 5000 begin infeasible (regression guard
    # on this problem: the answer sits on the limit, within the SQP's backoff)
    assert air.delay_margin_s[0] <= 0.04 * 1.05


@pytest.mark.parametrize(
    "extra, limit, message",
    [
        ("min_phase_margin_deg = 30.0\n", "0.04", "not min_phase_margin_deg"),
        ("", "0.04\n[tune.parameters.kp]\nbounds = [1.0, 5.0]\n", "set the linearised loop"),
    ],
)
def test_spec_refusals(extra, limit, message):
    with pytest.raises(TuneSpecError, match=message):
        _spec(limit, extra)


def test_spec_needs_the_delay_constraint():
    from pathlib import Path

    base = Path(__file__).resolve().parents[1] / CONFIG
    src = SPEC.format(base=base, limit="0.04").replace("min_delay_margin_s = 0.04",
                                                       "max_hf_fraction = 0.3")  # fmt: skip
    with pytest.raises(TuneSpecError, match="constrains min_delay_margin_s"):
        parse_tune_spec(src)


def test_hafc_grad_gives_the_closed_loop_margin_the_forward_path_gives(tmp_path, capsys):
    """``hafc grad`` on a closed-loop spec: the aircraft margin at the tuner's starts equals the
    forward runs' (``tuner.grid_values``: the NumPy analysis' coupling, not the traced one)."""
    import json

    from hafc_jax.cli.main import main
    from hafc_jax.tuning import tuner

    spec = _spec()
    path = tmp_path / "cl.toml"
    from pathlib import Path

    base = Path(__file__).resolve().parents[1] / CONFIG
    path.write_text(SPEC.format(base=base, limit="0.04"))
    assert main(["grad", str(path), "--json"]) == 0
    pts = json.loads(capsys.readouterr().out)["points"]
    assert [set(p["gradient"]) for p in pts] == [{"objective", QUANTITY}] * 2
    ref = tuner.grid_values(spec, {"gamma": np.array([300.0, 5000.0]), "mu": np.array([0.05] * 2)})
    got = np.array([p["values"][QUANTITY] for p in pts])
    np.testing.assert_allclose(got, ref[QUANTITY], rtol=1e-9)
    assert all(p["gradient"][QUANTITY]["d/dln gamma"] < 0 for p in pts)  # more rate, less margin
