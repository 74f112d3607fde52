"""A long cluster sweep with worker kills: 10^5 combinations on ``--cluster local:2`` (the
production LocalCluster), two workers SIGKILLed at random moments, the client's and the
workers' resident memory sampled over time; the merged file must be bitwise equal to the
single-process sweep of the same spec (every numeric dataset: docs/cluster.md, "Faults").

    python benchmarks/cluster_faults.py            # 100,000 combinations: a few minutes
    python benchmarks/cluster_faults.py --quick    # 4,000: the CI smoke run (~1 minute)

The cheapest honest configuration: the linear rate plant of configs/linear_damaged_wing.toml
with NASA's synthetic model (no trim), direct law, a 0.2 s horizon (20 steps at dt = 10 ms),
histories every 10 steps (3 samples), so the run is the cluster's bookkeeping (tasks, shards,
merges, kills, restarts) more than compute. Kills: after a random number of chunks written
(drawn uniformly in 20-40% and 55-75% of the sweep), a random worker of the two; its nanny
restarts it. RSS: every second, of this process (the client, with the scheduler in it) and of
each worker process alive at that moment (VmRSS from /proc). Writes JSON to
benchmarks/results/cluster_faults_<host>.json (or --out) and exits 1 unless bitwise equal.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the suite's bitwise file comparison
from cluster_scaling import spec_text as cluster_spec  # noqa: E402  (this folder)


def spec_text(n_gamma: int, n_mu: int, duration: float) -> str:
    return cluster_spec(n_gamma, n_mu, duration, "cluster_faults", "save_every = 10\n")


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _progress(prefix, dask_scheduler):
    ev = dask_scheduler.get_events()
    return sum(len(ev[k]) for k in list(ev) if k.startswith(prefix))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="4,000 combinations (CI smoke run)")
    ap.add_argument("--out", type=Path, default=None, help="JSON path (default results/)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=0.2, help="seconds flown per run")
    ap.add_argument("--seed", type=int, default=18)
    args = ap.parse_args()
    n_gamma, n_mu = (100, 40) if args.quick else (1000, 100)
    batch, block = (250, 500) if args.quick else (1000, 4000)

    tmp = Path(tempfile.mkdtemp(prefix="hafc-cluster-faults-"))
    os.environ["HAFC_JAX_CACHE_DIR"] = str(tmp / "cache")  # fresh, shared by the workers
    os.environ.setdefault("JAX_PLATFORMS", "cpu")

    import distributed
    from test_reliability_sigkill import assert_bitwise_equal

    import hafc_jax
    from hafc_jax.cache import enable_compilation_cache
    from hafc_jax.sweep import Engine, Options, loads_spec, run_sweep
    from hafc_jax.sweep.backend import closed_loop_backend, prepare
    from hafc_jax.sweep.cluster import PROGRESS_TOPIC, Cluster, _open_client, run_cluster_sweep

    hafc_jax.enable_x64()
    enable_compilation_cache(min_compile_time_s=0.0)
    spec = loads_spec(spec_text(n_gamma, n_mu, args.duration))
    config, params, sim, _ = closed_loop_backend(spec)
    n = n_gamma * n_mu
    n_chunks = -(-n // batch)
    rng = np.random.default_rng(args.seed)
    res: dict = {
        "host": socket.gethostname(),
        "cpus": os.cpu_count(),
        "combinations": n,
        "steps_per_run": round(args.duration / config.dt),
        "batch": batch,
        "block": block,
        "workers": args.workers,
        "distributed": distributed.__version__,
        "load_start": round(os.getloadavg()[0], 2),
    }
    print(f"{n} combinations, batch {batch}, block {block}, local:{args.workers}", flush=True)

    t0 = time.perf_counter()
    engine = Engine(config, params, sim, prepare=prepare(config))
    run_sweep(spec, tmp / "single.h5", engine, Options(batch_size=batch, progress=False))
    res["single_wall_s"] = time.perf_counter() - t0
    print(f"single process: {res['single_wall_s']:.1f} s", flush=True)

    t0 = time.perf_counter()
    client, close = _open_client(f"local:{args.workers}")
    client.wait_for_workers(args.workers, timeout=120)
    res["cluster_start_s"] = time.perf_counter() - t0
    samples: list[dict] = []
    kills: list[dict] = []
    stop = threading.Event()
    t_start = time.perf_counter()

    def sample():
        pids: dict = {}
        while not stop.is_set():
            try:
                pids = client.run(os.getpid)
            except Exception:  # a worker dying between the two calls: next time
                pass
            workers = {str(p): rss_mb(p) for p in pids.values()}
            samples.append({
                "t": round(time.perf_counter() - t_start, 2),
                "client_mb": rss_mb(os.getpid()),
                "workers_mb": {k: v for k, v in workers.items() if v is not None},
            })  # fmt: skip
            stop.wait(1.0)

    def kill():
        bounds = ((0.2, 0.4), (0.55, 0.75))
        for lo, hi in bounds:
            k = int(rng.uniform(lo, hi) * n_chunks)
            while not stop.is_set():
                if client.run_on_scheduler(_progress, PROGRESS_TOPIC) >= k:
                    break
                time.sleep(0.05)
            if stop.is_set():
                return
            pids = client.run(os.getpid)
            addr = sorted(pids)[int(rng.integers(len(pids)))]
            os.kill(pids[addr], signal.SIGKILL)
            kills.append({"t": round(time.perf_counter() - t_start, 2), "after_chunks": k,
                          "pid": pids[addr]})  # fmt: skip
            print(f"SIGKILL worker pid {pids[addr]} after {k} of {n_chunks} chunks", flush=True)

    threads = [threading.Thread(target=f, daemon=True) for f in (sample, kill)]
    for t in threads:
        t.start()
    try:
        on = Cluster(client, block_size=block, compilation_cache=True, log=lambda s: None)
        options = Options(batch_size=batch, progress=False)
        report = run_cluster_sweep(spec, tmp / "cluster.h5", engine, on, options)
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=30)
        close()
    res["cluster_wall_s"] = time.perf_counter() - t_start
    try:
        assert_bitwise_equal(tmp / "cluster.h5", tmp / "single.h5")
        res["bitwise_equal"] = True
    except AssertionError as exc:
        res["bitwise_equal"] = False
        res["difference"] = str(exc)
    res["kills"] = kills
    res["tasks"] = len(report.tasks)
    res["rows_merged"] = int(sum(t["merged"] for t in report.tasks))
    res["rows_run"] = int(sum(t["n_run"] for t in report.tasks))  # finished tasks only
    res["rows_found_done"] = int(sum(t["n_found_done"] for t in report.tasks))
    res["shard_folder_left"] = (tmp / "cluster.h5.shards").exists()
    cl = [s["client_mb"] for s in samples if s["client_mb"]]
    per_worker = [v for s in samples for v in s["workers_mb"].values()]
    q = max(1, len(samples) // 4)
    res["rss_mb"] = {
        "samples": len(samples),
        "client_min": min(cl), "client_max": max(cl),
        "client_first_quarter_mean": float(np.mean(cl[:q])),
        "client_last_quarter_mean": float(np.mean(cl[-q:])),
        "worker_min": min(per_worker), "worker_max": max(per_worker),
        "worker_first_quarter_max": max(v for s in samples[:q] for v in s["workers_mb"].values()),
        "worker_last_quarter_max": max(v for s in samples[-q:] for v in s["workers_mb"].values()),
    }  # fmt: skip
    res["rss_series"] = samples
    res["load_end"] = round(os.getloadavg()[0], 2)
    ok = (
        res["bitwise_equal"]
        and len(kills) == 2
        and res["rows_merged"] == n
        and report.n_run == n
        and not res["shard_folder_left"]
    )
    r = res["rss_mb"]
    print(
        f"cluster: {res['cluster_wall_s']:.1f} s, {len(kills)} kills, {res['tasks']} tasks, "
        f"{res['rows_merged']} rows merged ({res['rows_found_done']} found done in shards); "
        f"bitwise equal: {res['bitwise_equal']}; RSS client {r['client_min']:.0f}-"
        f"{r['client_max']:.0f} MB, workers {r['worker_min']:.0f}-{r['worker_max']:.0f} MB "
        f"(last quarter max {r['worker_last_quarter_max']:.0f})",
        flush=True,
    )
    out = (
        args.out or ROOT / "benchmarks" / "results" / f"cluster_faults_{socket.gethostname()}.json"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    print(f"wrote {out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
