"""Tuner against a brute-force grid (issue 9): (ln Gamma, mu) for the direct law and
(ln Gamma, ln R) for the hybrid RLS law on the damaged GTM, under a minimum predicted delay
margin.

For each case: a 32 x 32 grid over the box (evenly spaced in the tuner's coordinates; forward
runs, batched 256 at a time), its best feasible point (status ok, predicted pitch delay margin
at the plant input >= the limit); the tuner from two starts (one batch) and its best feasible
point; both checked by the analysis and by simulation (delay bisection of
``studies.prediction``); costs in forward runs, a gradient counted as its measured cost (the
wall time of one batched gradient call per point over that of a forward run at the grid's
batch size, both compiled). Also the horizon dependence of the unconstrained optimum (item 6):
Gamma scans at 10 s and 20 s.

``nice python benchmarks/tuning_study.py [--quick]`` writes docs/figures/tuning_study.json,
out/tuning_{direct,hybrid}.tune.h5 (with the grid as the objective map) and
docs/figures/tuning_{direct,hybrid}.png.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COMMON = """
base = "{base}"
[overrides]
duration_s = {T}
doublet_half_period_s = 1.0
pe_window_s = [1.0, {T}]
delay_max_s = 0.3
"""
CASES = {
    "direct": """
name = "tuning_direct"
{common}
direct = true
indirect = "none"
[tune]
steps = {steps}
learning_rate = 0.06
penalty = 10.0
multiplier_every = 3
check_iterations = 6
[tune.parameters]
gamma = {{bounds = [10.0, 3e4], coords = "log", start = [30.0, 1e4]}}
mu = {{bounds = [0.0, 0.5], coords = "linear", start = [0.4, 0.05]}}
[tune.constraints]
min_delay_margin_s = {dm}
""",
    "hybrid": """
name = "tuning_hybrid"
{common}
direct = true
indirect = "rls"
[tune]
steps = {steps}
learning_rate = 0.06
penalty = 10.0
multiplier_every = 3
check_iterations = 6
[tune.parameters]
gamma = {{bounds = [10.0, 3e4], coords = "log", start = [30.0, 1e4]}}
r = {{bounds = [0.1, 1e4], coords = "log", start = [1e3, 1.0]}}
[tune.constraints]
min_delay_margin_s = {dm}
""",
}


def spec_text(case, T, steps, dm):
    common = COMMON.format(base=ROOT / "configs" / "gtm_damaged_wing.toml", T=T)
    return CASES[case].format(common=common, steps=steps, dm=dm)


def measured_ratio(spec, n_points, n_fwd=256):
    """Seconds per point of a batched gradient call (n_points) over seconds per forward run
    (batch n_fwd), both after compilation (the best of 3)."""
    import jax
    import jax.numpy as jnp

    from hafc_jax.closed_loop import default_params, simulate_batch, stack_params
    from hafc_jax.tuning.gradient import gradient_function
    from hafc_jax.tuning.tuner import _run_batch, config_of, start_points

    cfg = config_of(spec)
    from hafc_jax.closed_loop import structure

    fn = gradient_function(structure(cfg), spec.names, spec.coords, spec.quantities(),
                           spec.objective(), spec.tune.mode, True)  # fmt: skip
    x = jnp.asarray(np.resize(start_points(spec), (n_points, len(spec.names))))
    run, tables, vectors, cn = _run_batch(spec, cfg, n_points)
    jax.block_until_ready(fn(x, run, tables, vectors, cn))
    tg = min(_timed(lambda: fn(x, run, tables, vectors, cn)) for _ in range(3)) / n_points
    b = stack_params([default_params(cfg)] * n_fwd)
    jax.block_until_ready(simulate_batch(cfg, b))
    tf = min(_timed(lambda: simulate_batch(cfg, b)) for _ in range(3)) / n_fwd
    return tg / tf, tg, tf


def _timed(f):
    import jax

    t = time.perf_counter()
    jax.block_until_ready(f())
    return time.perf_counter() - t


def run_case(case, T, steps, dm, n_grid, out_dir):
    from hafc_jax.io.tune_store import TuneWriter, read_tune
    from hafc_jax.plotting import save
    from hafc_jax.plotting.tuning import tune_figure
    from hafc_jax.tuning.spec import parse_tune_spec
    from hafc_jax.tuning.tuner import check, objective_map, tune

    spec = parse_tune_spec(spec_text(case, T, steps, dm))
    t0 = time.perf_counter()
    grid = objective_map(spec, n_grid)
    t_grid = time.perf_counter() - t0
    J = np.where(grid["feasible"], grid["objective"], np.inf)
    i, j = np.unravel_index(np.argmin(J), J.shape)
    from hafc_jax.tuning.gradient import to_params

    def point(ii, jj):
        p = np.asarray(to_params(np.array([grid["x"][ii], grid["y"][jj]]), spec.coords))
        return dict(zip(spec.names, map(float, p), strict=True))

    grid_best = {"params": point(i, j), "objective": float(J[i, j]),
                 "delay_margin_s": float(grid["delay_margin_s"][i, j])}  # fmt: skip
    ok = grid["status"] == 0
    Jo = np.where(ok, grid["objective"], np.inf)
    iu, ju = np.unravel_index(np.argmin(Jo), Jo.shape)
    grid_unconstrained = {"params": point(iu, ju), "objective": float(Jo[iu, ju]),
                          "delay_margin_s": float(grid["delay_margin_s"][iu, ju]),
                          "hf_fraction": float(grid["hf_fraction"][iu, ju])
                          if "hf_fraction" in grid else None}  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"tuning_{case}.tune.h5"
    t0 = time.perf_counter()
    with TuneWriter(path, spec, overwrite=True) as w:
        res = tune(spec, store=w, progress=False)
        t_tune = time.perf_counter() - t0
        w.write_json("best", res["best"])
        w.write_map(grid)
        best = res["best"]
        chk = check(spec, best["params"]) if best else None
        chk_grid = check(spec, grid_best["params"])
        w.write_json("check", chk)
    ratio, tg, tf = measured_ratio(spec, res["starts"])
    n_grads = res["calls"] * res["starts"]
    fig = tune_figure(read_tune(path), f"{case}: tuner vs {n_grid}x{n_grid} grid, T = {T:g} s")
    save(fig, ROOT / "docs" / "figures" / f"tuning_{case}.png")
    hist = res["history"]
    return {
        "case": case, "horizon_s": T, "min_delay_margin_s": dm, "spec": spec.source_toml,
        "grid": {"n": n_grid, "runs": int(grid["runs"]), "seconds": t_grid,
                 "best_feasible": grid_best, "check": chk_grid,
                 "best_unconstrained": grid_unconstrained,
                 "diverged_fraction": float(np.mean(grid["status"] != 0))},
        "tuner": {"best": best, "check": chk, "iterations": res["calls"],
                  "starts": res["starts"], "gradient_evaluations": n_grads,
                  "seconds_incl_compile": t_tune,
                  "diverged_iterates": int(np.sum(hist["status"] != 0)),
                  "objective_path": hist["objective"].tolist(),
                  "params_path": hist["params"].tolist()},
        "cost": {"gradient_over_forward": ratio, "gradient_s_per_point": tg,
                 "forward_s_per_run": tf, "tuner_forward_equivalents": n_grads * ratio,
                 "grid_forward_runs": int(grid["runs"]),
                 "fraction_of_grid": n_grads * ratio / grid["runs"],
                 "fraction_of_32x32": n_grads * ratio / 1024,
                 "tuner_wall_s_excl_compile": float(hist["seconds"][-1])},
        "tuner_over_grid_objective": (best["objective"] / grid_best["objective"]) if best
        else None,
    }  # fmt: skip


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


def main(argv=None):
    import hafc_jax

    hafc_jax.enable_x64()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 x 8 grid, 4 s, 5 steps (a check)")
    ap.add_argument("--horizon", type=float, default=10.0)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--grid", type=int, default=32)
    ap.add_argument("--dm", type=float, default=0.05, help="min predicted delay margin, s")
    ap.add_argument("--cases", default="direct,hybrid")
    ap.add_argument("--skip-horizon", action="store_true", help="no 10 s / 20 s Gamma scan")
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures" / "tuning_study.json"))
    args = ap.parse_args(argv)
    T, steps, n = (5.0, 5, 8) if args.quick else (args.horizon, args.steps, args.grid)
    res = {"cases": {}}
    for case in args.cases.split(","):
        r = run_case(case, T, steps, args.dm, n, ROOT / "out")
        res["cases"][case] = r
        print(json.dumps({k: r[k] for k in ("grid", "cost", "tuner_over_grid_objective")},
                         indent=1, default=float))  # fmt: skip
        print(json.dumps({"tuner_best": r["tuner"]["best"], "check": r["tuner"]["check"]},
                         default=float))  # fmt: skip
    if not (args.quick or args.skip_horizon):
        res["horizon"] = horizon_scan()
        print(json.dumps({k: {kk: v[kk] for kk in ("best_gamma", "best_objective",
                                                  "first_diverged_gamma")}
                          for k, v in res["horizon"].items()}))  # fmt: skip
    Path(args.out).write_text(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
