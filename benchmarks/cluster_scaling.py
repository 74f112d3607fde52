"""Cluster sweep scaling: 1 vs 2 Dask workers against the single-process runner, and the
overhead per task (scheduling, shard create + write, merge) against the task's compute.

Run by hand (not a test; needs ``pip install -e ".[cluster]"``)::

    nice python benchmarks/cluster_scaling.py            # about 5 minutes on 2 busy cores
    python benchmarks/cluster_scaling.py --quick         # about 2 minutes

On the linear rate plant of configs/linear_damaged_wing.toml with NASA's synthetic model (no
trim), direct law, histories stored (``save_every`` 5), the same grid and batch size for all:

1. ``run_sweep`` in this process (compile included, and the rate after the first chunk);
2. for N = 1 and 2: a ``LocalCluster`` of N one-thread worker processes (start-up timed), then
   ``run_cluster_sweep`` twice on it: *cold* (each worker loads the compiled batch from the
   persistent compilation cache the single-process run filled) and *warm* (the workers hold it
   in memory: the steady state of a long sweep);
3. per task of the warm runs: the worker's compute (``simulate_batch`` calls and waiting for
   their results), its shard create/resume and writes, the client's merge, and the scheduling
   gap (worker time not spent in a task: ``(wall x N - sum of task times) / tasks``).

The load average of the machine (other users included) is recorded before and after each
phase. Prints a table and writes JSON to benchmarks/results/cluster_scaling_<host>.json.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def spec_text(n_gamma: int, n_mu: int, duration: float, name: str = "cluster_scaling",
              extra: str = "") -> str:  # fmt: skip
    """The linear-plant Gamma x mu sweep of the cluster benchmarks (``extra``: more overrides)."""
    return f"""
name = "{name}"
base = "{ROOT / "configs" / "linear_damaged_wing.toml"}"
[overrides]
linear_model = "nasa_synthetic"
duration_s = {duration}
{extra}direct = true
[grid]
gamma = {{linspace = [0.0, 2000.0, {n_gamma}]}}
mu = {{linspace = [0.0, 1.0, {n_mu}]}}
"""


def load() -> float:
    return round(os.getloadavg()[0], 2)


def task_stats(report, wall: float) -> dict:
    tasks = report.tasks
    n = len(tasks)
    mean = lambda k: statistics.fmean(t[k] for t in tasks)  # noqa: E731
    busy = sum(t["seconds"] for t in tasks)
    return {
        "tasks": n,
        "combos_per_task": report.n_run / n,
        "compute_s": mean("seconds_compute"),
        "shard_open_s": mean("seconds_open"),
        "shard_write_s": mean("seconds_write"),
        "setup_s": mean("seconds_setup"),
        "merge_s": mean("seconds_merge"),
        "scheduling_gap_s": max(0.0, (wall * report.n_workers - busy) / n),
        "compiles": sum(t["compiles"] for t in tasks),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a smaller grid")
    ap.add_argument("--out", type=Path, default=None, help="JSON path (default results/)")
    ap.add_argument("--n-gamma", type=int, default=None)
    ap.add_argument("--n-mu", type=int, default=4)
    ap.add_argument("--duration", type=float, default=4.0, help="seconds flown per run")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--block", type=int, default=64, help="combinations per task")
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args()
    n_gamma = args.n_gamma or (32 if args.quick else 96)

    tmp = Path(tempfile.mkdtemp(prefix="hafc-cluster-bench-"))
    os.environ["HAFC_JAX_CACHE_DIR"] = str(tmp / "cache")  # a fresh cache, shared by workers
    os.environ.setdefault("JAX_PLATFORMS", "cpu")

    import distributed

    import hafc_jax
    from hafc_jax.cache import enable_compilation_cache
    from hafc_jax.sweep import Engine, Options, loads_spec, run_sweep
    from hafc_jax.sweep.backend import closed_loop_backend, prepare
    from hafc_jax.sweep.cluster import Cluster, run_cluster_sweep

    hafc_jax.enable_x64()
    enable_compilation_cache(min_compile_time_s=0.0)
    spec = loads_spec(spec_text(n_gamma, args.n_mu, args.duration))
    config, params, sim, _ = closed_loop_backend(spec)
    n = n_gamma * args.n_mu
    steps = round(args.duration / config.dt)
    res: dict = {
        "host": socket.gethostname(),
        "cpus": os.cpu_count(),
        "grid": n,
        "duration_s": args.duration,
        "steps_per_run": steps,
        "batch": args.batch,
        "block": args.block,
        "distributed": distributed.__version__,
    }
    print(f"grid {n} runs of {steps} steps, batch {args.batch}, block {args.block}", flush=True)

    la0 = load()
    t0 = time.perf_counter()
    r = run_sweep(
        spec,
        tmp / "single.h5",
        Engine(config, params, sim, prepare=prepare(config)),
        Options(batch_size=args.batch, progress=False),
    )
    wall = time.perf_counter() - t0
    res["single"] = {
        "wall_s": wall,
        "first_chunk_s": r.first_chunk_seconds,
        "steady_combos_per_s": r.combos_per_s,
        "load": [la0, load()],
    }
    print(
        f"single process: {wall:.1f} s (first chunk with compile {r.first_chunk_seconds:.1f} s),"
        f" {r.combos_per_s:.1f} combos/s after it; load {la0} -> {load()}",
        flush=True,
    )

    for nw in [int(x) for x in args.workers.split(",")]:
        la0 = load()
        t0 = time.perf_counter()
        lc = distributed.LocalCluster(
            n_workers=nw, threads_per_worker=1, processes=True, dashboard_address=":0"
        )
        client = distributed.Client(lc)
        start_s = time.perf_counter() - t0
        entry: dict = {"cluster_start_s": start_s}
        try:
            for phase in ("cold", "warm"):
                t0 = time.perf_counter()
                rep = run_cluster_sweep(
                    spec,
                    tmp / f"cl{nw}_{phase}.h5",
                    Engine(config, params, sim),
                    Cluster(client, args.block, compilation_cache=True, log=lambda s: None),
                    Options(batch_size=args.batch, progress=False),
                )
                wall = time.perf_counter() - t0
                entry[phase] = {
                    "wall_s": wall,
                    "combos_per_s": n / wall,
                    **task_stats(rep, wall),
                    "load": [la0, load()],
                }
                la0 = load()
                print(
                    f"{nw} worker(s) {phase}: {wall:.1f} s, {n / wall:.1f} combos/s "
                    f"(cluster start {start_s:.1f} s); load {entry[phase]['load']}",
                    flush=True,
                )
        finally:
            client.close()
            lc.close()
        res[f"workers_{nw}"] = entry

    w = {k: v for k, v in res.items() if k.startswith("workers_")}
    if "workers_1" in w and "workers_2" in w:
        res["speedup_2_vs_1_warm"] = (
            w["workers_1"]["warm"]["wall_s"] / w["workers_2"]["warm"]["wall_s"]
        )
    print("\nper task (warm runs)         " + "".join(f"{k:>14}" for k in w))
    for key in (
        "combos_per_task",
        "compute_s",
        "shard_open_s",
        "shard_write_s",
        "merge_s",
        "scheduling_gap_s",
    ):
        print(f"  {key:26}" + "".join(f"{v['warm'][key]:14.3f}" for v in w.values()))
    if "speedup_2_vs_1_warm" in res:
        print(f"speed-up 2 vs 1 worker (warm): {res['speedup_2_vs_1_warm']:.2f}x")
    out = args.out or ROOT / "benchmarks" / "results" / f"cluster_scaling_{res['host']}.json"
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
