"""``hafc tune`` on a robust problem against what a user would pick instead (issue 19 item 6).

The problem is ``sweeps/tune/robust_direct.toml``: the direct law's per-axis rates (gamma_p,
gamma_q, gamma_r) and mu, four parameters, over twelve scenarios (damage cases 0, 1, 3, 4 at
80, 100, 130 kt); the objective the softmax (T = 0.1) of the scenarios' ISE over the three axes,
a predicted delay margin >= 0.05 s on every axis at every scenario. Contenders, in this process,
with warm compiled functions (each one's programs are compiled by a warm-up call first, outside
every clock):

- **tuner**: ``tune`` with ``verify = 0`` (the problem as the contenders see it: feasible by the
  analysis' predicted margins at every scenario; its scan and SQP) then ``check``; its
  wall-clock ``T`` is the budget of the others;
- **tuner, verified**: the spec as it is (``verify = 3``: the answer stable in simulation at
  the constraint's delay at every scenario, the predicted limit raised where it was not);
- **random search**: points uniform in the tuner's coordinates, ``--batch`` points x 12
  scenarios per forward batch (``grid_values``: the same reduction and feasibility), batches
  until ``T`` has passed; and the same with ``10 T`` (the reference the tuner must come within
  2% of);
- **Optuna TPE** (``optuna.samplers.TPESampler``, seeded, constraints by
  ``Trial.set_constraint``): one trial is one batched evaluation of every scenario (12 runs),
  trials until ``T`` has passed.

Every answer is then checked by simulation at every scenario (stable at 10 delays up to 0.05 s,
what ``verify`` checks; before 2026-12-24 at 0.05 s alone), outside the budgets, and each
contender's feasible points are checked in order of J (at most 64) for its best point that is
also stable there: what the verified tuner is compared with. Reported: the
objectives, their ratios (``tuner / other``; the goal at most 0.95 at equal wall-clock, at most
1.02 against ``10 T`` random search; ``verified_*``: the verified tuner against the contenders'
best verified points), runs, the load average.

``nice python benchmarks/robust_tuning.py`` writes ``benchmarks/results/robust_tuning.json``
(``--out``); ``--spec`` races another tune spec (e.g.
``sweeps/tune/robust_direct_closed_loop.toml``: every contender's feasibility by the aircraft's
linearised loop, written to ``robust_tuning_<stem>.json``), ``--reference-factor`` the reference
random search's budget; ``--quick`` is a smoke run (the linear plant, two scenarios, tiny
budgets).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "sweeps" / "tune" / "robust_direct.toml"
QUICK = """
name = "robust_quick"
base = "{root}/configs/linear_damaged_wing.toml"
[overrides]
duration_s = 6.0
doublet_start_s = 0.2
doublet_half_period_s = 0.5
pe_window_s = [0.2, 1.5]
[tune]
steps = 3
starts = 2
verify = 1
check_iterations = 1
reduce = "softmax"
[tune.parameters]
gamma_p = {{bounds = [10.0, 1e4], coords = "log"}}
gamma_q = {{bounds = [10.0, 1e4], coords = "log"}}
gamma_r = {{bounds = [10.0, 1e4], coords = "log"}}
mu = {{bounds = [0.0, 0.5], coords = "linear"}}
[tune.objective]
ise_weights = [1.0, 1.0, 1.0]
[tune.constraints]
min_delay_margin_s = 0.05
[scenarios]
damage_case = [0, 4]
"""


def _points(spec, u):
    """Run-parameter values (name -> (M,)) of unit-box points ``u (M, n)``."""
    import jax.numpy as jnp

    from hafc_jax.tuning.gradient import to_params
    from hafc_jax.tuning.tuner import bounds_in_coords

    lo, hi = bounds_in_coords(spec)
    p = np.asarray(to_params(jnp.asarray(lo + (hi - lo) * u), spec.coords))
    return {k: p[:, i] for i, k in enumerate(spec.names)}


def _size(scen) -> int:
    """Runs per point: the scenarios, or 1 for a spec without a set."""
    return scen.size if scen is not None else 1


def _feasible(pts, res) -> list[tuple[float, dict]]:
    """A batch's feasible points (by the analysis at every scenario) as (J, params)."""
    return [(float(res["objective"][k]), {n: float(v[k]) for n, v in pts.items()})
            for k in np.flatnonzero(res["feasible"])]  # fmt: skip


def _result(found: list, runs: int, seconds: float, **extra) -> dict:
    found = sorted(found, key=lambda f: f[0])
    best = found[0] if found else (np.inf, None)
    return {"objective": best[0], "params": best[1], "runs": runs, "seconds": seconds,
            "feasible_points": found[:64], **extra}  # fmt: skip


def random_search(spec, scen, budget_s, batch, seed, max_runs=None):
    """Uniform points, ``batch`` at a time, until ``budget_s`` has passed (or, given
    ``max_runs``, until that many runs are done: a budget the machine's load cannot shrink)."""
    from hafc_jax.tuning.tuner import grid_values

    rng = np.random.default_rng(seed)
    found, runs, t0 = [], 0, time.perf_counter()
    while (runs < max_runs) if max_runs else (time.perf_counter() - t0 < budget_s):
        pts = _points(spec, rng.uniform(size=(batch, len(spec.names))))
        res = grid_values(spec, pts, batch * _size(scen), scen)
        found += _feasible(pts, res)
        runs += res["runs"]
    return _result(found, runs, time.perf_counter() - t0)


def optuna_search(spec, scen, budget_s, seed):
    import optuna

    from hafc_jax.tuning.tuner import bounds_in_coords, grid_values

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    lo, hi = bounds_in_coords(spec)
    found = []

    def objective(trial):
        u = np.array([[trial.suggest_float(f"u{i}", 0.0, 1.0) for i in range(len(lo))]])
        pts = _points(spec, u)
        res = grid_values(spec, pts, _size(scen), scen)
        found.extend(_feasible(pts, res))
        # constraints <= 0 are feasible: the worst normalised constraint, +1 where a run failed
        viol = float(np.max(res["violation"][0])) if res["violation"].size else 0.0
        trial.set_constraint("margins", viol + (1.0 if res["status"][0] != 0 else 0.0))
        trial.set_user_attr("runs", int(res["runs"]))
        return float(np.log(max(res["objective"][0], 1e-300)))

    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < budget_s:
        study.optimize(objective, n_trials=1)
    seconds = time.perf_counter() - t0
    runs = sum(t.user_attrs["runs"] for t in study.trials)
    return _result(found, runs, seconds, trials=len(study.trials))


def simulated(spec, scen, params):
    """Stable at every one of the 10 delays up to the constraint's in every scenario (one batch;
    ``tuner.stable_up_to_delays``, what ``verify`` checks), and which scenarios are not."""
    from hafc_jax.tuning.tuner import stable_up_to_delays

    if params is None:
        return {"stable_everywhere": False, "unstable": []}
    ok = stable_up_to_delays(spec, params, spec.tune.constraints["min_delay_margin_s"], scen)
    labels = scen.labels if scen is not None else ("the run",)
    return {"stable_everywhere": bool(ok.all()),
            "unstable": [labels[k] for k in np.flatnonzero(~ok)]}  # fmt: skip


def best_verified(spec, scen, found: list) -> dict:
    """The lowest-J feasible point that is also stable at the constraint's delay in every
    scenario (``found`` in order of J)."""
    for k, (J, params) in enumerate(found):
        if simulated(spec, scen, params)["stable_everywhere"]:
            return {"objective": J, "params": params, "rank": k, "checked": k + 1}
    return {"objective": np.inf, "params": None, "rank": None, "checked": len(found)}


def timed_tune(spec, scen):
    from hafc_jax.tuning.tuner import check, tune

    t0 = time.perf_counter()
    res = tune(spec, progress=False)
    chk = check(spec, res["best"]["params"], scen=scen) if res["best"] else {}
    best = res["best"] or {}
    return {"objective": best.get("objective", np.inf), "params": best.get("params"),
            "seconds": time.perf_counter() - t0, "iterations": res["calls"],
            "starts": res["starts"], "limits": res["limits"], "check": chk}  # fmt: skip


def run(spec, batch, seed, reference_factor, budget_s=None):
    from hafc_jax.tuning.tuner import check, grid_values, scenarios_of, tune

    scen = scenarios_of(spec)
    # warm-up: every program each contender calls, compiled outside the clocks
    t = time.perf_counter()
    warm = tune(spec.model_copy(update={"tune": spec.tune.model_copy(update={"steps": 1})}),
                progress=False)  # fmt: skip
    if warm["best"] is not None:
        check(spec, warm["best"]["params"], scen=scen)
    u = np.full((1, len(spec.names)), 0.5)
    grid_values(spec, _points(spec, np.repeat(u, batch, 0)), batch * _size(scen), scen)
    grid_values(spec, _points(spec, u), _size(scen), scen)
    warm_s = time.perf_counter() - t

    unverified = spec.model_copy(update={"tune": spec.tune.model_copy(update={"verify": 0})})
    tuner = timed_tune(unverified, scen)
    budget = budget_s or tuner["seconds"]  # the contenders' budget: the tuner's own time
    out = {
        "tuner": tuner,
        "tuner_verified": timed_tune(spec, scen),
        "random": random_search(spec, scen, budget, batch, seed),
        "optuna": optuna_search(spec, scen, budget, seed),
    }
    if reference_factor:  # named 10x for the default factor; the factor used is in the results
        out["random_10x"] = random_search(spec, scen, reference_factor * budget, batch, seed + 1)
    for v in out.values():
        v["simulated"] = simulated(spec, scen, v["params"])
        if "feasible_points" in v:
            v["verified"] = best_verified(spec, scen, v.pop("feasible_points"))
    J, Jv = out["tuner"]["objective"], out["tuner_verified"]["objective"]
    others = [k for k in ("random", "optuna", "random_10x") if k in out]
    ratios = {k: J / out[k]["objective"] for k in others}
    ratios |= {f"verified_{k}": Jv / out[k]["verified"]["objective"] for k in others}
    return {"spec": spec.name, "scenarios": list(scen.labels) if scen else [],
            "excluded": list(scen.excluded) if scen else [],
            "budget_s": budget, "warm_up_s": warm_s, "batch": batch,
            "reference_factor": reference_factor, "ratios_tuner_over": ratios,
            **out}  # fmt: skip


def reference_only(spec, path: Path, batch, seed, runs) -> dict:
    """Add the reference random search to an earlier race's results, its budget in runs.

    ``runs`` sets the reference's size, whatever the load: ``--reference-runs`` is what ``k``
    tuner wall-clocks buy at the rate the earlier race measured for random search (its
    faster contender, runs per second). The tuner's answer is the earlier race's."""
    from hafc_jax.tuning.tuner import grid_values, scenarios_of

    res = json.loads(path.read_text())
    scen = scenarios_of(spec)
    u = np.full((batch, len(spec.names)), 0.5)
    grid_values(spec, _points(spec, u), batch * _size(scen), scen)  # warm-up, outside the clock
    rate = max(res[k]["runs"] / res[k]["seconds"] for k in ("random", "random_10x"))
    ref = random_search(spec, scen, 0.0, batch, seed + 2, max_runs=runs)
    ref["simulated"] = simulated(spec, scen, ref["params"])
    ref["verified"] = best_verified(spec, scen, ref.pop("feasible_points"))
    ref["rate_runs_per_s"] = rate
    ref["tuner_wall_clocks"] = ref["runs"] / (rate * res["budget_s"])
    res["random_reference"] = ref
    res["ratios_tuner_over"]["random_reference"] = res["tuner"]["objective"] / ref["objective"]
    res["ratios_tuner_over"]["verified_random_reference"] = (
        res["tuner_verified"]["objective"] / ref["verified"]["objective"]
    )
    return res


def main(argv=None):
    import hafc_jax

    hafc_jax.enable_x64()
    from hafc_jax.tuning.spec import load_tune_spec, parse_tune_spec

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run (linear plant, tiny)")
    ap.add_argument("--batch", type=int, default=32, help="random search points per batch")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--spec", default=str(SPEC), help="the tune spec raced (default: %(default)s)")
    ap.add_argument(
        "--reference-factor",
        type=float,
        default=10.0,
        help="the reference random search's budget in tuner wall-clocks; 0: none",
    )
    ap.add_argument("--out", default=None,
                    help="results JSON (default benchmarks/results/<spec stem>.json)")  # fmt: skip
    ap.add_argument("--budget-s", type=float, default=None,
                    help="the contenders' budget, s (default: the tuner's in-process time; "
                         "e.g. a warm `hafc tune` command's wall-clock)")  # fmt: skip
    ap.add_argument("--reference-runs", type=int, default=0,
                    help="add a reference random search of this many runs to the spec's "
                         "earlier results (--out) and nothing else")  # fmt: skip
    a = ap.parse_args(argv)
    load0 = os.getloadavg()
    name = "robust_tuning" if Path(a.spec) == SPEC else f"robust_tuning_{Path(a.spec).stem}"
    name += f"_budget{a.budget_s:g}s" if a.budget_s else ""
    a.out = a.out or str(ROOT / "benchmarks" / "results" / f"{name}.json")
    if a.reference_runs:
        t0 = time.perf_counter()
        res = reference_only(load_tune_spec(a.spec), Path(a.out), a.batch, a.seed,
                             a.reference_runs)  # fmt: skip
        ref = res["random_reference"]
        ref["load_average"] = {"before": load0, "after": os.getloadavg()}
        ref["process_s"] = time.perf_counter() - t0
        Path(a.out).write_text(json.dumps(res, indent=2, default=float))
        print(f"reference: J = {ref['objective']:.5g} in {ref['seconds']:.1f} s "
              f"({ref['runs']} runs, {ref['tuner_wall_clocks']:.2f} tuner wall-clocks), "
              f"verified J = {ref['verified']['objective']:.5g}; tuner / it: "
              f"{res['ratios_tuner_over']['random_reference']:.4f}, verified "
              f"{res['ratios_tuner_over']['verified_random_reference']:.4f}")  # fmt: skip
        return 0
    if a.quick:
        spec = parse_tune_spec(QUICK.format(root=ROOT))
        res = run(spec, batch=4, seed=a.seed, reference_factor=1.5)
    else:
        res = run(load_tune_spec(a.spec), batch=a.batch, seed=a.seed,
                  reference_factor=a.reference_factor, budget_s=a.budget_s)  # fmt: skip
    res["load_average"] = {"before": load0, "after": os.getloadavg()}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2, default=float))
    for k in ("tuner", "tuner_verified", "random", "optuna", "random_10x"):
        if k not in res:
            continue
        r = res[k]
        v = r.get("verified")
        ver = f"; best verified J = {v['objective']:.5g} (rank {v['rank']})" if v else ""
        print(f"{k:>14}: J = {r['objective']:.5g} in {r['seconds']:.1f} s "
              f"({r.get('runs', '-')} runs), stable at the limit in every scenario: "
              f"{r['simulated']['stable_everywhere']}{ver}")  # fmt: skip
    print("tuner / other:", {k: round(v, 4) for k, v in res["ratios_tuner_over"].items()})
    print(f"load average {res['load_average']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
