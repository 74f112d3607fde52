"""`hafc tune` against the 32 x 32 grid a user would sweep instead, as commands, warm caches.

Issue 19's two-parameter, one-scenario race: the direct law on (ln Gamma, mu), damage case 4,
100 kt, 10 s, predicted delay margin >= 0.05 s, the tune spec's defaults (verification by
simulation on). What a user waits for, in wall-clock of the commands (each a fresh process,
caches warm from one run before the timed ones):

- ``hafc tune SPEC`` (the search, the verification and the final check);
- ``hafc sweep GRID`` over the same box (32 x 32, log Gamma x linear mu) plus ``hafc analyze
  --no-aircraft`` of its file (the paper's predicted margins the grid is then filtered with:
  the tuner's constraint; the aircraft-aware margins that ``hafc analyze`` adds by default cost
  ~50 ms a run and are not this problem's).

The answers are compared on the tuner's own objective and constraint, evaluated for the grid's
1,024 points in this process (``tuning.tuner.grid_values``: the analysis at every point); the
grid's best feasible point against the tuner's answer (both by the analysis), and both answers
run at 0.05 s to see which holds in simulation. Each warm tune call's fixed cost (``fixed_cost``:
its wall-clock less its search, from the tune file's ``timings``) is reported beside it.

``python benchmarks/tune_vs_grid.py [--repeats 3] [--out FILE.json]``; ``--quick``: a
smoke run (the linear plant, an 8 x 8 grid, one repeat).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# the command a user types: the console script (``entry``: JAX's settings, among them one host
# device per core, made before JAX is imported). ``python -c "from hafc_jax.cli.main import
# main"`` imports JAX first and runs on one device (and exits ~1 s later); it was this
# benchmark's harness until 2026-12-24.
HAFC = [sys.executable, "-c", "import sys; from hafc_jax.cli.main import entry; sys.exit(entry())"]
OVERRIDES = """[overrides]
direct = true
indirect = "none"
duration_s = {T}
"""
TUNE = """name = "race_tune"
base = "{base}"
{overrides}
[tune.parameters]
gamma = {{bounds = [10.0, 3e4], coords = "log"}}
mu = {{bounds = [0.0, 0.5], coords = "linear"}}
[tune.constraints]
min_delay_margin_s = 0.05
"""
GRID = """name = "race_grid"
base = "{base}"
{overrides}
[grid]
gamma = {{logspace = [1.0, {top}, {n}]}}
mu = {{linspace = [0.0, 0.5, {n}]}}
[output]
histories = false
"""


def _timed(argv: list[str], env: dict) -> float:
    t = time.perf_counter()
    p = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=1800)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(argv[3:])} failed:\n{p.stderr[-2000:]}")
    return time.perf_counter() - t


def _grid_answer(tune_spec, n: int) -> dict:
    from hafc_jax.tuning.tuner import grid_values

    g = np.logspace(1.0, np.log10(3e4), n)
    m = np.linspace(0.0, 0.5, n)
    G, M = np.meshgrid(g, m, indexing="ij")
    pts = {"gamma": G.ravel(), "mu": M.ravel()}
    res = grid_values(tune_spec, pts)
    J = np.where(res["feasible"], res["objective"], np.inf)
    k = int(np.argmin(J))
    return {"objective": float(J[k]), "params": {"gamma": float(G.ravel()[k]),
            "mu": float(M.ravel()[k])}, "delay_margin_s": float(res["delay_margin_s"][k]),
            "feasible_points": int(np.sum(res["feasible"]))}  # fmt: skip


def _stable(tune_spec, params) -> bool:
    from hafc_jax.tuning.tuner import stable_at_delay

    return bool(stable_at_delay(tune_spec, params, 0.05))


def run(quick: bool, repeats: int, work: Path) -> dict:
    import hafc_jax

    hafc_jax.enable_x64()
    from hafc_jax.io.tune_store import read_tune
    from hafc_jax.tuning.spec import load_tune_spec

    plant = "linear_damaged_wing" if quick else "gtm_damaged_wing"
    n, T = (8, 10.0) if quick else (32, 10.0)
    base = ROOT / "configs" / f"{plant}.toml"
    ov = OVERRIDES.format(T=T)
    (work / "tune.toml").write_text(TUNE.format(base=base, overrides=ov))
    (work / "grid.toml").write_text(GRID.format(base=base, overrides=ov, top=np.log10(3e4), n=n))
    env = {**os.environ, "HAFC_JAX_CACHE_DIR": str(work / "cache")}
    tune_cmd = [*HAFC, "tune", str(work / "tune.toml"), "-o", str(work / "t.h5"),
                "--no-progress", "--overwrite"]  # fmt: skip
    sweep_cmd = [*HAFC, "sweep", str(work / "grid.toml"), "-o", str(work / "g.h5"),
                 "--no-progress", "--overwrite"]  # fmt: skip
    # the paper's predicted margins (the tuner's constraint); the aircraft's linearised loop
    # (issue 20, on by default, ~50 ms a run on the host) is not what this problem asks
    analyze_cmd = [*HAFC, "analyze", str(work / "g.h5"), "--no-aircraft"]
    cold = {"tune_s": _timed(tune_cmd, env), "sweep_s": _timed(sweep_cmd, env),
            "analyze_s": _timed(analyze_cmd, env)}  # fmt: skip
    warm = {"tune_s": [], "sweep_s": [], "analyze_s": []}
    fixed = []
    for _ in range(repeats):  # interleaved, so that a change of the machine's load hits both
        warm["tune_s"].append(_timed(tune_cmd, env))
        fixed.append(fixed_cost(warm["tune_s"][-1], read_tune(work / "t.h5")["timings"]))
        warm["sweep_s"].append(_timed(sweep_cmd, env))
        warm["analyze_s"].append(_timed(analyze_cmd, env))
    spec = load_tune_spec(work / "tune.toml")
    best = read_tune(work / "t.h5")["best"]
    grid = _grid_answer(spec, n)
    tune_answer = {"objective": float(best["objective"]), "params": best["params"]}
    med = {k: float(np.median(v)) for k, v in warm.items()}
    grid_s = med["sweep_s"] + med["analyze_s"]
    return {
        "plant": plant, "grid": f"{n} x {n}", "duration_s": T, "repeats": repeats,
        "load_average_before": os.getloadavg()[0], "cold_first_run_s": cold, "warm_s": warm,
        "warm_median_s": med, "grid_total_s": grid_s,
        "tune_over_grid_wall_clock": med["tune_s"] / grid_s,
        "tune": tune_answer, "grid_best_feasible": grid,
        "tune_over_grid_objective": tune_answer["objective"] / grid["objective"],
        "stable_at_0.05_s": {"tune": _stable(spec, tune_answer["params"]),
                             "grid": _stable(spec, grid["params"])},
        "tune_fixed_cost": fixed,
        "tune_fixed_cost_median_s": float(np.median([f["fixed_s"] for f in fixed])),
    }  # fmt: skip


def fixed_cost(wall_s: float, timings: dict) -> dict:
    """Issue 19 item 5's fixed cost of one warm ``hafc tune`` call: its wall-clock less its
    search, i.e. less every gradient call at the median of the calls after the first (the first
    also loads the compiled gradient program: that part is fixed cost) and less the verify
    rounds (the search's own checks). The rest is the start (imports, spec, trims, set-up), the
    loading of the programs, the final check and the file."""
    calls = list(timings["calls_s"])
    later = float(np.median(calls[1:])) if len(calls) > 1 else 0.0
    search = later * len(calls) + float(sum(timings["verify_s"]))
    return {"wall_s": wall_s, "fixed_s": wall_s - search, "first_call_s": calls[0],
            "later_call_median_s": later, "calls": len(calls),
            "verify_s": float(sum(timings["verify_s"])), "check_s": timings["check_s"]}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run (linear plant, 8 x 8)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the JSON file (default benchmarks/results/tune_vs_grid_vm.json)",
    )
    a = ap.parse_args(argv)
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="hafc_race_") as d:
        res = run(a.quick, 1 if a.quick else a.repeats, Path(d))
    res["load_average_at_start"] = load
    name = "tune_vs_grid_quick.json" if a.quick else "tune_vs_grid_vm.json"
    path = a.out or ROOT / "benchmarks" / "results" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=2, default=float) + "\n")
    print(json.dumps({k: res[k] for k in ("warm_median_s", "grid_total_s",
                      "tune_over_grid_wall_clock", "tune_over_grid_objective",
                      "stable_at_0.05_s", "tune_fixed_cost_median_s")}, indent=2))  # fmt: skip
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
