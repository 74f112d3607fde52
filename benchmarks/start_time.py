"""How fast a command starts (issue 21 item 3, issue 19 item 5), against a baseline revision.

Two sides, each in a cache folder of its own, their runs interleaved (a change of the machine's
speed hits both): this checkout, and with ``--baseline REV`` that revision of the engine (a
``git worktree`` of it, first on ``PYTHONPATH``; ``--baseline-path DIR`` puts more in front, e.g.
a folder holding the ``ml_dtypes`` the baseline was measured with). Each side runs the console
script (``entry``: the command a user types):

- ``hafc simulate configs/gtm_damaged_wing.toml --set duration_s=3 --json``: once on empty
  caches, then ``--repeats`` times warm (issue 21: warm <= 1.5 s, first <= 10 s). The metrics'
  JSON of the two sides is compared byte for byte;
- ``hafc tune sweeps/tune/race_direct_2p.toml``: once on empty caches, then warm: its wall-clock,
  its fixed cost (``tune_vs_grid.fixed_cost``: the call less its search; issue 19: <= 3 s) and,
  where the tune file records it, the end of its first gradient call since the process started
  (issue 21: <= 3 s).

``python benchmarks/start_time.py [--baseline REV] [--baseline-path DIR] [--repeats 5]
[--cold-repeats 1] [--out FILE.json]`` (``--cold-repeats N``: N first runs a side, each on empty
caches of its own, interleaved, the side that starts alternating; their median is reported);
``--quick``: one warm run of the simulation, no tune (CI's smoke run).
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
sys.path.insert(0, str(ROOT / "benchmarks"))
from tune_vs_grid import fixed_cost  # noqa: E402

HAFC = [sys.executable, "-c", "import sys; from hafc_jax.cli.main import entry; sys.exit(entry())"]
SIMULATE = ["simulate", str(ROOT / "configs" / "gtm_damaged_wing.toml"), "--set",
            "duration_s=3", "--json"]  # fmt: skip
TUNE_SPEC = ROOT / "sweeps" / "tune" / "race_direct_2p.toml"


def _run(argv: list[str], env: dict) -> tuple[float, str]:
    # from the cache folder's parent: ``python -c`` puts the working directory first on the
    # path, and a checkout's own hafc_jax there would shadow the baseline's
    cwd = Path(env["HAFC_JAX_CACHE_DIR"]).parent
    t = time.perf_counter()
    p = subprocess.run([*HAFC, *argv], env=env, capture_output=True, text=True, timeout=1800,
                       cwd=cwd)  # fmt: skip
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise SystemExit(f"hafc {' '.join(argv[:2])} failed:\n{p.stderr[-2000:]}")
    return wall, p.stdout


def _tune(env: dict, out: Path) -> dict:
    import h5py

    wall, _ = _run(["tune", str(TUNE_SPEC), "-o", str(out), "--no-progress", "--overwrite"], env)
    with h5py.File(out, "r") as f:
        timings = json.loads(f.attrs["timings"])
    row = fixed_cost(wall, timings)
    row["first_call_ends_s"] = timings.get("first_call_ends_s")
    return row


def _side(name: str, work: Path, pythonpath: list[str]) -> dict:
    env = {**os.environ, "HAFC_JAX_CACHE_DIR": str(work / f"cache_{name}")}
    env.pop("HAFC_JAX_CACHE", None)
    if pythonpath:
        env["PYTHONPATH"] = os.pathsep.join([*pythonpath, env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
    return env


def _package(env: dict) -> str:
    """Where a side's ``hafc_jax`` comes from (the check that the baseline is the baseline)."""
    p = subprocess.run([sys.executable, "-c", "import hafc_jax, ml_dtypes; print(hafc_jax."
                        "__file__, ml_dtypes.__version__)"], env=env, capture_output=True,
                       text=True, cwd=Path(env["HAFC_JAX_CACHE_DIR"]).parent)  # fmt: skip
    return p.stdout.strip()


def run(
    repeats: int, quick: bool, baseline: str | None, extra: list[str], work: Path, cold: int = 1
) -> dict:
    sides = {"this": _side("this", work, [])}
    if baseline:
        tree = work / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree),
                        baseline], check=True, capture_output=True)  # fmt: skip
        sides["baseline"] = _side("baseline", work, [*extra, str(tree)])
    out: dict = {k: {"simulate_first_s": None, "simulate_warm_s": [], "tune_first_s": None,
                     "tune_warm": [], "hafc_jax": _package(env)}
                 for k, env in sides.items()}  # fmt: skip
    outputs = {}
    try:
        for k, env in sides.items():
            out[k]["simulate_first_s"], _ = _run(SIMULATE, env)
            out[k]["simulate_cold_s"] = [out[k]["simulate_first_s"]]
            if not quick:
                t = time.perf_counter()
                _tune(env, work / f"t_{k}.h5")
                out[k]["tune_first_s"] = time.perf_counter() - t
        for i in range(1, cold):  # more first runs, each on empty caches of its own, interleaved
            order = list(sides.items())  # the side that starts alternates (this, then baseline)
            for k, env in order[::-1] if i % 2 else order:
                fresh = {**env, "HAFC_JAX_CACHE_DIR": str(work / f"cache_{k}_cold{i}")}
                out[k]["simulate_cold_s"].append(_run(SIMULATE, fresh)[0])
        for _ in range(1 if quick else repeats):  # interleaved
            for k, env in sides.items():
                wall, outputs[k] = _run(SIMULATE, env)
                out[k]["simulate_warm_s"].append(wall)
                if not quick:
                    out[k]["tune_warm"].append(_tune(env, work / f"t_{k}.h5"))
    finally:
        if baseline:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(work / "baseline")], capture_output=True)  # fmt: skip
    for k in sides:
        s = out[k]
        s["simulate_warm_median_s"] = float(np.median(s["simulate_warm_s"]))
        s["simulate_cold_median_s"] = float(np.median(s["simulate_cold_s"]))
        if s["tune_warm"]:
            s["tune_fixed_cost_median_s"] = float(np.median([r["fixed_s"] for r in s["tune_warm"]]))
            ends = [r["first_call_ends_s"] for r in s["tune_warm"] if r["first_call_ends_s"]]
            s["tune_first_call_ends_median_s"] = float(np.median(ends)) if ends else None
    res = {"sides": out, "baseline": baseline, "baseline_path": extra, "repeats": repeats}
    if baseline:
        res["simulate_metrics_identical"] = outputs["this"] == outputs["baseline"]
        b, t = out["baseline"], out["this"]
        res["simulate_warm_ratio"] = t["simulate_warm_median_s"] / b["simulate_warm_median_s"]
        res["simulate_cold_ratio"] = t["simulate_cold_median_s"] / b["simulate_cold_median_s"]
        if not quick:
            res["tune_fixed_cost_ratio"] = (t["tune_fixed_cost_median_s"]
                                            / b["tune_fixed_cost_median_s"])  # fmt: skip
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=None, help="a git revision to run beside this checkout")
    ap.add_argument("--baseline-path", action="append", default=[], metavar="DIR",
                    help="more in front of the baseline's PYTHONPATH (repeatable)")  # fmt: skip
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cold-repeats", type=int, default=1, metavar="N",
                    help="first runs on empty caches per side (each in a cache folder of its "
                    "own; the median is reported)")  # fmt: skip
    ap.add_argument("--quick", action="store_true", help="smoke run: one warm simulation")
    ap.add_argument("--out", type=Path, default=None, help="the JSON file (default "
                    "benchmarks/results/start_time_vm.json)")  # fmt: skip
    a = ap.parse_args(argv)
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="hafc_start_") as d:
        res = run(a.repeats, a.quick, a.baseline, a.baseline_path, Path(d), a.cold_repeats)
    res["load_average_at_start"], res["load_average_at_end"] = load, os.getloadavg()[0]
    res["when_utc"] = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    text = json.dumps(res, indent=2)
    print(text)
    if a.out is not None or not a.quick:
        path = a.out or ROOT / "benchmarks" / "results" / "start_time_vm.json"
        path.write_text(text + "\n")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
