"""The tuner against a brute-force grid (issue 9; docs/tuning.md section 6): (ln Gamma, mu) for
the direct law and (ln Gamma, ln R) for the hybrid RLS law on the damaged GTM, under a minimum
predicted delay margin.

For each case: brute-force grids over the box (32 x 32 and 48 x 48 by default, evenly spaced
in the tuner's coordinates; forward runs batched 256 at a time) and their best feasible points
(status ok, predicted pitch delay margin at the plant input >= the limit); the tuners
(``METHODS``: the trust-region SQP with a forward scan choosing its starts, and the previous
augmented Lagrangian with Adam) and their best feasible points; everything checked by the
analysis and by simulation (delay bisection of ``studies.prediction``). Costs in forward runs,
two counts, every evaluation counted (rejected trials included), compilation excluded for both
sides, all ratios measured in the same process (``measured_costs``): *wall-clock* -- a gradient
point as the seconds per point of the batched gradient call at the tuner's batch over the
seconds per run of a forward batch of 256 (the grid's), a scan run or a verification run as a
forward run at its batch over one at 256; *same batch* (the issue's "count a gradient as its
measured cost in forward runs") -- a gradient point as its seconds over those of a forward run
at the same batch, every forward run as one. Also the horizon dependence of the unconstrained
optimum (item 6): Gamma scans at 10 s and 20 s.

``hafc study tuning [--quick] [--out DIR] [--tunes T]`` writes DIR/tuning_study.json,
DIR/tuning_{direct,hybrid}.png (the first method's paths) and T/tuning_{direct,hybrid}_{sqp,sqp1,
al}.tune.h5 (with the finest grid as the objective map; T defaults to out/). It was
``benchmarks/tuning_study.py`` until 2026-12-25 (issue 17 item 8: a study, not a benchmark).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

BASE = "configs/gtm_damaged_wing.toml"  # relative to the checkout, as the other studies' specs
COMMON = """
base = "{base}"
[overrides]
duration_s = {T}
doublet_half_period_s = 1.0
pe_window_s = [1.0, {T}]
delay_max_s = 0.3
"""
TEMPLATE = """
name = "tuning_{{case}}"
{{common}}
direct = true
indirect = "{indirect}"
[tune]
steps = {{steps}}
check_iterations = 6
{{method}}
[tune.parameters]
gamma = {{{{bounds = [10.0, 3e4], coords = "log"{{start_gamma}}}}}}
{second} = {{{{bounds = {box}, coords = "{coords}"{{start_2}}}}}}
[tune.constraints]
min_delay_margin_s = {{dm}}
"""
# the two cases: the direct law's (ln Gamma, mu) and the hybrid RLS law's (ln Gamma, ln R)
CASES = {
    case: TEMPLATE.format(indirect=indirect, second=second, box=box, coords=coords)
    for case, indirect, second, box, coords in (
        ("direct", "none", "mu", "[0.0, 0.5]", "linear"),
        ("hybrid", "rls", "r", "[0.1, 1e4]", "log"),
    )
}


# The tuners compared. "sqp" (this study's method; its settings are the spec defaults of
# tuning/spec.py plus the scan, the stopping rule and the verification below): a 6 x 6 forward
# scan chooses 2 starts, trust-region SQP onto the linearised constraint, stop when converged
# (or after 3 iterations without a 0.1% improvement of the best feasible J); then up to 3
# checks of the answer by one run at the constraint's delay, each failure tightening the
# predicted margin's limit by 5% (verify was added after the first run of this study found the
# converged direct answer, on the predicted boundary, unstable at 0.05 s in simulation).
# "sqp1": the same from the scan's one best feasible point (starts = 1; both starts of "sqp"
# ended at the same point in the study's first runs, and a batch-1 gradient call costs less).
# "al": the previous run's augmented Lagrangian with Adam (docs/tuning.md's first table).
SQP = 'method = "sqp"\nscan = 6\npatience = 3\ntol = 1e-3\nverify = 3'
METHODS = {
    "sqp": (SQP, None),
    "sqp1": (SQP + "\nstarts = 1", None),
    "al": ('method = "augmented_lagrangian"\nlearning_rate = 0.06\npenalty = 10.0\n'
           "multiplier_every = 3",
           {"direct": ([30.0, 1e4], [0.4, 0.05]), "hybrid": ([30.0, 1e4], [1e3, 1.0])}),
}  # fmt: skip


def spec_text(case, T, steps, dm, method="sqp"):
    common = COMMON.format(base=BASE, T=T)
    block, starts = METHODS[method]
    sg = s2 = ""
    if starts is not None:
        a, b = starts[case]
        sg, s2 = f", start = {a}", f", start = {b}"
    return CASES[case].format(case=case, common=common, steps=steps, dm=dm, method=block,
                              start_gamma=sg, start_2=s2)  # fmt: skip


def measured_costs(spec, n_points, batches, n_fwd=256, repeats=5):
    """Seconds per point of the batched gradient call at ``n_points`` and seconds per run of a
    forward batch (``simulate_batch``) at ``n_points``, at each size in ``batches`` and at
    ``n_fwd`` (the grid's), all compiled, each the best of ``repeats`` taken in interleaved
    rounds (a slow stretch of a shared machine then hits every size alike), in one process:
    the ratios are what the cost accounting uses."""
    import jax
    import jax.numpy as jnp

    from hafc_jax.closed_loop import default_params, simulate_batch, stack_params, structure
    from hafc_jax.tuning.gradient import gradient_function
    from hafc_jax.tuning.tuner import _run_batch, bounds_in_coords, config_of

    cfg = config_of(spec)
    fn = gradient_function(structure(cfg), spec.names, spec.coords, spec.quantities(),
                           spec.objective(), spec.tune.mode, True)  # fmt: skip
    lo, hi = bounds_in_coords(spec)
    x = jnp.asarray(np.linspace(lo + 0.3 * (hi - lo), lo + 0.6 * (hi - lo), n_points))
    run, tables, vectors, cn = _run_batch(spec, cfg, n_points)
    calls = {"gradient": lambda: fn(x, run, tables, vectors, cn)}
    for nb in sorted({*batches, n_points, n_fwd}):
        b = stack_params([default_params(cfg)] * nb)
        calls[nb] = lambda b=b: simulate_batch(cfg, b)
    for f in calls.values():
        jax.block_until_ready(f())  # compiled before any timing
    best = dict.fromkeys(calls, np.inf)
    for _ in range(repeats):
        for k, f in calls.items():
            best[k] = min(best[k], _timed(f))
    tg = best.pop("gradient") / n_points
    fwd = {nb: t / nb for nb, t in best.items()}
    return {"gradient_s_per_point": tg, "gradient_batch": n_points, "repeats": repeats,
            "forward_s_per_run": {str(k): v for k, v in fwd.items()},
            "gradient_over_forward": tg / fwd[n_fwd],
            "gradient_over_forward_same_batch": tg / fwd[n_points],
            "forward_over_forward": {str(k): v / fwd[n_fwd] for k, v in fwd.items()}}  # fmt: skip


def _timed(f):
    import jax

    t = time.perf_counter()
    jax.block_until_ready(f())
    return time.perf_counter() - t


def _grid_best(spec, grid):
    from hafc_jax.tuning.gradient import to_params

    def point(ii, jj):
        p = np.asarray(to_params(np.array([grid["x"][ii], grid["y"][jj]]), spec.coords))
        return dict(zip(spec.names, map(float, p), strict=True))

    J = np.where(grid["feasible"], grid["objective"], np.inf)
    i, j = np.unravel_index(np.argmin(J), J.shape)
    ok = grid["status"] == 0
    Jo = np.where(ok, grid["objective"], np.inf)
    iu, ju = np.unravel_index(np.argmin(Jo), Jo.shape)
    return {
        "best_feasible": {"params": point(i, j), "objective": float(J[i, j]),
                          "delay_margin_s": float(grid["delay_margin_s"][i, j])},
        "best_unconstrained": {"params": point(iu, ju), "objective": float(Jo[iu, ju]),
                               "delay_margin_s": float(grid["delay_margin_s"][iu, ju])},
        "diverged_fraction": float(np.mean(grid["status"] != 0)),
    }  # fmt: skip


def _grids(spec0, grids) -> tuple[dict, dict]:
    """Each grid's best points and its objective map (the finest is the tuners' map)."""
    from hafc_jax.tuning.tuner import objective_map

    out, maps = {}, {}
    for n in grids:
        t0 = time.perf_counter()
        maps[n] = objective_map(spec0, n)
        g = _grid_best(spec0, maps[n])
        g.update(n=n, runs=int(maps[n]["runs"]), seconds=time.perf_counter() - t0)
        out[str(n)] = g
    return out, maps


def _tuner(spec, path: Path, objective_map) -> dict:
    """One tuner's run, its answer checked, written with the grid's map to ``path``."""
    from hafc_jax.io.tune_store import TuneWriter
    from hafc_jax.tuning.tuner import check, tune

    t0 = time.perf_counter()
    with TuneWriter(path, spec, overwrite=True) as w:
        res = tune(spec, store=w, progress=False)
        t_tune = time.perf_counter() - t0
        w.write_json("best", res["best"])
        w.write_map(objective_map)
        best = res["best"]
        chk = check(spec, best["params"]) if best else None
        w.write_json("check", chk)
    hist, scan = res["history"], res["scan"]
    return {
        "spec": spec.source_toml, "best": best, "check": chk, "iterations": res["calls"],
        "starts": res["starts"], "gradient_evaluations": res["calls"] * res["starts"],
        "scan_runs": scan["runs"] if scan else 0,
        "verify_runs": res["verify_runs"], "verify_rounds": res["verify_rounds"],
        "limits": res["limits"],
        "scan_chosen": ([np.asarray(scan["points"])[i].tolist() for i in scan["chosen"]]
                        if scan else None),
        "seconds_incl_compile": t_tune,
        "diverged_iterates": int(np.sum(hist["status"] != 0)),
        "objective_path": hist["objective"].tolist(),
        "params_path": hist["params"].tolist(),
        "feasible_path": hist["feasible"].astype(int).tolist(),
        "best_iteration": best["iteration"] if best else None,
    }  # fmt: skip


def _account(tr: dict, cost: dict, grids: dict) -> None:
    """A tuner's cost in forward runs (both counts) and its answer against each grid's."""
    # wall-clock count: every evaluation at its measured seconds over those of a run in
    # the grid's batch of 256 (what a user waits for on this machine)
    fwd_eq = tr["gradient_evaluations"] * cost["gradient_over_forward"]
    if tr["scan_runs"]:
        fwd_eq += tr["scan_runs"] * cost["forward_over_forward"][str(tr["scan_runs"])]
    fwd_eq += tr["verify_runs"] * cost["forward_over_forward"]["1"]  # batch-1 runs
    tr["forward_equivalents"] = fwd_eq
    # the count: a gradient point as its measured cost in forward runs of the
    # same batch, every forward run (scan, verification) as one run
    runs = (tr["gradient_evaluations"] * cost["gradient_over_forward_same_batch"]
            + tr["scan_runs"] + tr["verify_runs"])  # fmt: skip
    tr["forward_runs_same_batch"] = runs
    if tr["best"]:
        it = tr["best_iteration"] + 1
        tr["forward_equivalents_to_best"] = fwd_eq * it / tr["iterations"]
    tr["vs_grid"] = {}
    for n, g in grids.items():
        ref = g["best_feasible"]["objective"]
        tr["vs_grid"][n] = {
            "objective_ratio": tr["best"]["objective"] / ref if tr["best"] else None,
            "cost_fraction": fwd_eq / g["runs"],
            "cost_fraction_same_batch": runs / g["runs"],
            "within_2pct": bool(tr["best"] and tr["best"]["objective"] <= 1.02 * ref),
            "at_most_a_fifth": bool(fwd_eq <= g["runs"] / 5),
            "at_most_a_fifth_same_batch": bool(runs <= g["runs"] / 5),
            "grid_seconds": g["seconds"],
        }  # fmt: skip


def run_case(case, T, steps, dm, grids, dirs: tuple[Path, Path], methods=("sqp", "sqp1", "al")):
    """One case (direct or hybrid): the grids, the tuners, their costs; the first method's
    figure in ``dirs[0]``, every tuner's file in ``dirs[1]``."""
    fig_dir, tunes_dir = dirs
    from hafc_jax.io.tune_store import read_tune
    from hafc_jax.plotting import save
    from hafc_jax.plotting.tuning import tune_figure
    from hafc_jax.tuning.spec import parse_tune_spec
    from hafc_jax.tuning.tuner import check

    specs = {m: parse_tune_spec(spec_text(case, T, steps, dm, m)) for m in methods}
    spec0 = specs[methods[0]]
    out = {"case": case, "horizon_s": T, "min_delay_margin_s": dm, "tuners": {}}
    out["grids"], maps = _grids(spec0, grids)
    finest = max(grids)
    g_fine = out["grids"][str(finest)]
    g_fine["check"] = check(spec0, g_fine["best_feasible"]["params"])
    fig_dir.mkdir(parents=True, exist_ok=True)
    tunes_dir.mkdir(parents=True, exist_ok=True)
    for m in methods:
        path = tunes_dir / f"tuning_{case}_{m}.tune.h5"
        out["tuners"][m] = _tuner(specs[m], path, maps[finest])
        if m == methods[0]:
            title = f"{case}: {m} tuner vs {finest}x{finest} grid, T = {T:g} s"
            save(tune_figure(read_tune(path), title), fig_dir / f"tuning_{case}.png")
    scan_sizes = [specs[m].tune.scan ** 2 for m in methods if specs[m].tune.scan] + [1]
    costs = {n: measured_costs(spec0, n, scan_sizes)
             for n in sorted({tr["starts"] for tr in out["tuners"].values()})}  # fmt: skip
    out["cost"] = costs[out["tuners"][methods[0]]["starts"]]
    out["costs_by_batch"] = {str(n): c for n, c in costs.items()}
    for tr in out["tuners"].values():
        _account(tr, costs[tr["starts"]], out["grids"])
    return out


def horizon_scan(n=48):
    """Unconstrained ISE-optimal Gamma (direct law, mu = 0) at 10 s and 20 s (item 6)."""
    from hafc_jax.tuning.spec import parse_tune_spec
    from hafc_jax.tuning.tuner import grid_values

    out = {}
    for T in (10.0, 20.0):
        spec = parse_tune_spec(spec_text("direct", T, 1, 0.05))
        g = np.logspace(2, np.log10(3e4), n)
        res = grid_values(spec, {"gamma": g, "mu": np.zeros(n)}, chunk=n)
        J = np.where(res["status"] == 0, res["objective"], np.inf)
        k = int(np.argmin(J))
        out[f"{T:g}"] = {"gamma": g.tolist(), "objective": res["objective"].tolist(),
                         "status": res["status"].tolist(),
                         "delay_margin_s": res["delay_margin_s"].tolist(),
                         "best_gamma": float(g[k]), "best_objective": float(J[k]),
                         "first_diverged_gamma": float(g[np.argmax(res["status"] != 0)])
                         if np.any(res["status"] != 0) else None}  # fmt: skip
    return out


def run_study(out_dir, quick=False, horizon=10.0, steps=25, grids=(32, 48), dm=0.05,
              cases=("direct", "hybrid"), methods=("sqp", "sqp1", "al"), skip_horizon=False,
              tunes_dir=None):  # fmt: skip
    """The whole study (``quick``: an 8 x 8 grid, 8 s, 5 steps: a check); writes
    ``out_dir/tuning_study.json`` and the figures there, the tuners' files in ``tunes_dir``
    (default ``out_dir``), and returns the JSON's contents. The JSON records the number of JAX
    devices: the forward batches are split over them, which changes the measured costs (the
    documented run had one: ``HAFC_JAX_DEVICES=1``)."""
    import jax

    out_dir = Path(out_dir)
    tunes_dir = out_dir if tunes_dir is None else Path(tunes_dir)
    T, steps = (8.0, 5) if quick else (horizon, steps)  # verify needs >= 7.5 s
    grids = [8] if quick else list(grids)
    res = {"load_before": os.getloadavg(), "devices": len(jax.devices()), "cases": {}}
    t0 = time.perf_counter()
    for case in cases:
        r = run_case(case, T, steps, dm, grids, (out_dir, tunes_dir), tuple(methods))
        res["cases"][case] = r
        summary = {m: {"best": tr["best"], "vs_grid": tr["vs_grid"],
                       "forward_equivalents": tr["forward_equivalents"],
                       "forward_runs_same_batch": tr["forward_runs_same_batch"],
                       "iterations": tr["iterations"], "check": tr["check"]}
                   for m, tr in r["tuners"].items()}  # fmt: skip
        print(json.dumps({"case": case, "grids": r["grids"], "cost": r["cost"],
                          "tuners": summary}, indent=1, default=float))  # fmt: skip
    if not (quick or skip_horizon):
        res["horizon"] = horizon_scan()
        print(json.dumps({k: {kk: v[kk] for kk in ("best_gamma", "best_objective",
                                                  "first_diverged_gamma")}
                          for k, v in res["horizon"].items()}))  # fmt: skip
    res["load_after"] = os.getloadavg()
    res["seconds"] = time.perf_counter() - t0
    (out_dir / "tuning_study.json").write_text(json.dumps(res, indent=1, default=float))
    return res
