"""Sweep throughput: JAX ``simulate_batch`` against a NumPy port of the same closed loop.

Run by hand (not a test)::

    python benchmarks/sweep_throughput.py            # a few minutes on 2 busy cores
    python benchmarks/sweep_throughput.py --quick    # about a minute
    python benchmarks/sweep_throughput.py --synthetic  # NASA model + synthetic damage: no trim

In one process, on the linear rate plant of configs/linear_damaged_wing.toml (direct law (15)
with e-modification, first-order actuators; tests/reference/numpy_port/linear.py says what the port
implements):

1. JAX ``simulate_batch`` for each batch size: lower + compile timed on its own (AOT), then the
   median of ``--repeats`` runs of the compiled function, each ended by ``block_until_ready``.
2. NumPy vectorised (the same RK4 step on a leading batch axis): median of the same repeats.
3. NumPy per-combination (one run at a time): the median of a few single runs gives the cost
   of one run; the cost of a batch is that times the batch size (extrapolated, and marked so).
4. Agreement: the NumPy batch's metrics against JAX's (max relative difference), so the ratio
   compares the same computation.
5. Peak memory of the chunked sweep (``hafc_jax.sweep.run_sweep``, fixed batch size, HDF5
   output with histories) over two grid sizes: the RSS above the level before each sweep,
   sampled every 2 ms by a thread. Flat in grid size is the claim.

Prints a table and writes JSON to benchmarks/results/throughput_<host>.json.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tests" / "reference"))  # the NumPy port

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy_port as nb  # noqa: E402  (tests/reference/numpy_port, the linear plant)

import hafc_jax  # noqa: E402
from hafc_jax.closed_loop import (  # noqa: E402
    RunParams,
    build,
    compiled_batch,
    default_params,
    inputs,
    load_config,
)

hafc_jax.enable_x64()  # float64 unless HAFC_JAX_X64=0

CONFIG = ROOT / "configs" / "linear_damaged_wing.toml"


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


class PeakRSS:
    """Peak resident set size while the ``with`` block runs (a 2 ms sampling thread)."""

    def __enter__(self):
        gc.collect()
        self.start = _rss_bytes()
        self.peak = self.start
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _sample(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, _rss_bytes())
            time.sleep(0.002)

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _rss_bytes())


def batch_params(config, n: int) -> RunParams:
    """A spread of learning rates and e-modification weights (the rest the config's)."""
    base = default_params(config)
    if n == 1:
        gamma, mu = np.array([config.gamma[1]]), np.array([0.1])
    else:
        gamma = np.logspace(0.0, np.log10(3e3), n)
        mu = np.where(np.arange(n) % 2 == 0, 0.0, 0.1)
    leaves = {k: jnp.full((n,), v, dtype=v.dtype) for k, v in base._asdict().items()}
    leaves.update(dict.fromkeys(("gamma_p", "gamma_q", "gamma_r"), jnp.asarray(gamma)))
    leaves.update(dict.fromkeys(("mu_p", "mu_q", "mu_r"), jnp.asarray(mu)))
    return RunParams(**leaves)


def _median_time(fn, repeats: int) -> tuple[float, list[float], object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def _max_rel(port: dict, traj) -> float:
    worst = 0.0
    for name, v in port.items():
        ref = np.asarray(traj.final.W if name == "W" else getattr(traj.metrics, name), float)
        v = np.asarray(v, float)
        same = (ref == v) | (np.isnan(ref) & np.isnan(v))
        scale = max(float(np.max(np.abs(ref[np.isfinite(ref)]), initial=0.0)), 1e-300)
        with np.errstate(invalid="ignore"):
            d = np.where(same, 0.0, np.abs(v - ref) / np.maximum(np.abs(ref), 1e-12 * scale))
        worst = max(worst, float(np.max(d)))
    return worst


def bench_batches(config, batches, repeats, single_runs) -> tuple[list[dict], dict]:
    model = nb.port_model(config)
    steps = config.n_steps
    fn = compiled_batch(config)

    # NumPy per-combination: the cost of one run (the same for every batch size)
    p1 = jax.tree_util.tree_map(lambda a: a[0], batch_params(config, 1))
    t_single, single_times, single_out = _median_time(
        lambda: nb.simulate_single(config, model, p1), single_runs
    )
    rows, check = [], {}
    for n in batches:
        params = jax.device_put(batch_params(config, n))
        args = inputs(config, params)  # tables, vector leaves, the trims (host side)
        t0 = time.perf_counter()
        lowered = fn.lower(*args[:2], params, args[2])
        t_lower = time.perf_counter() - t0
        t0 = time.perf_counter()
        exe = lowered.compile()
        t_compile = time.perf_counter() - t0

        def run_jax(exe=exe, params=params, args=args):
            return jax.block_until_ready(exe(*args[:2], params, args[2]))

        t_jax, jax_times, traj = _median_time(run_jax, repeats)
        with np.errstate(all="ignore"):  # frozen diverged runs may overflow in the trial step
            t_vec, vec_times, port = _median_time(
                lambda params=params: nb.simulate_vectorised(config, model, params), repeats
            )
        agree = _max_rel(port, traj)
        if n == 1:
            check["single_vs_jax_max_rel"] = _max_rel(
                single_out, jax.tree_util.tree_map(lambda a: a[0], traj)
            )
        t_per = t_single * n  # extrapolated from single runs
        rows.append(
            dict(
                batch=n,
                steps=steps,
                jax_lower_s=t_lower,
                jax_compile_s=t_compile,
                jax_run_s=t_jax,
                jax_run_times_s=jax_times,
                numpy_vectorised_s=t_vec,
                numpy_vectorised_times_s=vec_times,
                numpy_per_combination_s=t_per,
                numpy_per_combination_extrapolated=n > 1,
                jax_run_steps_per_s=n * steps / t_jax,
                numpy_vectorised_run_steps_per_s=n * steps / t_vec,
                numpy_per_combination_run_steps_per_s=steps / t_single,
                speedup_vs_vectorised=t_vec / t_jax,
                speedup_vs_per_combination=t_per / t_jax,
                numpy_vs_jax_max_rel=agree,
            )
        )
        print(
            f"  batch {n:5d}: jax {t_jax:8.3f} s (compile {t_lower + t_compile:5.1f} s), "
            f"numpy vec {t_vec:8.3f} s, per-comb {t_per:8.2f} s (extrap.), "
            f"max rel diff {agree:.1e}",
            flush=True,
        )
    check["numpy_single_run_s"] = t_single
    check["numpy_single_run_times_s"] = single_times
    check["max_rel_all_batches"] = max(r["numpy_vs_jax_max_rel"] for r in rows)
    return rows, check


SPEC = """
name = "memory_probe"
base = "{base}"
[overrides]
{overrides}
[grid]
gamma = {{linspace = [0.0, 3000.0, {n_gamma}]}}
mu = {{linspace = [0.0, 1.0, {n_mu}]}}
[output]
histories = true
"""


def bench_memory(config_overrides: dict, sizes, batch_size: int, duration: float) -> list[dict]:
    from hafc_jax.sweep import Engine, Options, loads_spec, run_sweep
    from hafc_jax.sweep.backend import closed_loop_backend, prepare

    ov = dict(config_overrides, duration_s=duration)
    ov_toml = "\n".join(f"{k} = {json.dumps(v)}" for k, v in ov.items())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # warm-up sweep (one chunk): compile and first-touch allocations happen here
        for label, n in [("warm-up", batch_size), *[(f"{n}", n) for n in sizes]]:
            n_gamma = 100 if n >= 100 else n
            n_mu = n // n_gamma
            spec = loads_spec(
                SPEC.format(base=CONFIG, overrides=ov_toml, n_gamma=n_gamma, n_mu=n_mu)
            )
            config, base_params, sim_batch, _ = closed_loop_backend(spec, CONFIG)
            out = Path(tmp) / f"sweep_{label}.h5"
            with PeakRSS() as mem:
                rep = run_sweep(
                    spec,
                    out,
                    Engine(config, base_params, sim_batch, prepare=prepare(config)),
                    Options(batch_size=batch_size, progress=False),
                )
            row = dict(
                grid=label,
                combinations=rep.n_total,
                batch_size=rep.batch_size,
                chunks=rep.n_chunks,
                steps=config.n_steps,
                seconds=rep.seconds,
                rss_before_mib=mem.start / 2**20,
                rss_peak_mib=mem.peak / 2**20,
                rss_increase_mib=(mem.peak - mem.start) / 2**20,
                file_mib=out.stat().st_size / 2**20,
            )
            rows.append(row)
            print(
                f"  sweep {label:>7}: {rep.n_total:6d} combos, {rep.n_chunks:3d} chunks, "
                f"{rep.seconds:6.1f} s, RSS before {row['rss_before_mib']:7.1f} MiB, "
                f"peak +{row['rss_increase_mib']:6.1f} MiB, file {row['file_mib']:.1f} MiB",
                flush=True,
            )
            out.unlink()
    return rows


def _table(rows) -> str:
    head = (
        "| batch | steps | JAX compile s | JAX run s | JAX run-steps/s | NumPy vec s "
        "| NumPy vec run-steps/s | NumPy per-comb s (extrap.) | JAX / vec | JAX / per-comb |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['batch']} | {r['steps']} | {r['jax_lower_s'] + r['jax_compile_s']:.1f} "
            f"| {r['jax_run_s']:.4f} | {r['jax_run_steps_per_s']:.3g} "
            f"| {r['numpy_vectorised_s']:.3f} | {r['numpy_vectorised_run_steps_per_s']:.3g} "
            f"| {r['numpy_per_combination_s']:.2f} | {r['speedup_vs_vectorised']:.2f}x "
            f"| {r['speedup_vs_per_combination']:.0f}x |"
        )
    return "\n".join(lines)


def _mem_table(rows) -> str:
    lines = [
        "| grid | combinations | batch | chunks | steps | s | RSS before MiB | peak increase MiB |",
        "|" + "---|" * 8,
    ]
    for r in rows:
        lines.append(
            f"| {r['grid']} | {r['combinations']} | {r['batch_size']} | {r['chunks']} "
            f"| {r['steps']} | {r['seconds']:.1f} | {r['rss_before_mib']:.0f} "
            f"| {r['rss_increase_mib']:.1f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer batch sizes, shorter horizon")
    ap.add_argument("--synthetic", action="store_true", help="linear_model = nasa_synthetic")
    ap.add_argument("--batches", type=str, default=None, help="comma-separated batch sizes")
    ap.add_argument("--duration", type=float, default=None, help="horizon, s")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    batches = [1, 64, 256] if args.quick else [1, 16, 64, 256, 1024]
    if args.batches:
        batches = [int(b) for b in args.batches.split(",")]
    # the doublet starts at 1 s: a shorter horizon would compare runs that never leave trim
    duration = args.duration or (1.5 if args.quick else 2.0)
    mem_sizes = [500, 5000] if args.quick else [1000, 10000]
    overrides = {"duration_s": duration}
    if args.synthetic:
        overrides["linear_model"] = "nasa_synthetic"
    config = load_config(CONFIG, overrides)

    host = socket.gethostname()
    info = dict(
        host=host,
        platform=platform.platform(),
        python=platform.python_version(),
        numpy=np.__version__,
        jax=jax.__version__,
        backend=jax.default_backend(),
        devices=[str(d) for d in jax.devices()],
        cpu_count=os.cpu_count(),
        load_average_start=os.getloadavg(),
        x64=bool(jax.config.jax_enable_x64),
        config=str(CONFIG.relative_to(ROOT)),
        overrides=overrides,
        dt=config.dt,
        steps=config.n_steps,
    )
    print(
        f"{host}: jax {jax.__version__} on {jax.default_backend()} ({os.cpu_count()} CPUs, "
        f"load {info['load_average_start'][0]:.1f}), x64={info['x64']}, "
        f"{config.n_steps} steps of {config.dt} s",
        flush=True,
    )
    t0 = time.perf_counter()
    build(config)  # trim + linearise (GTM matrices): host set-up, not part of any timing
    info["build_s"] = time.perf_counter() - t0
    print(f"  plant build (trim, linearise) {info['build_s']:.1f} s", flush=True)

    rows, check = bench_batches(config, batches, args.repeats, single_runs=3)
    mem_overrides = {k: v for k, v in overrides.items() if k != "duration_s"}
    mem = bench_memory(mem_overrides, mem_sizes, batch_size=256, duration=1.2)
    info["load_average_end"] = os.getloadavg()

    best_jax = max(r["jax_run_steps_per_s"] for r in rows)
    best_vec = max(r["numpy_vectorised_run_steps_per_s"] for r in rows)
    per_comb = rows[0]["numpy_per_combination_run_steps_per_s"]
    summary = dict(
        best_jax_run_steps_per_s=best_jax,
        best_numpy_vectorised_run_steps_per_s=best_vec,
        numpy_per_combination_run_steps_per_s=per_comb,
        best_vs_best_vectorised=best_jax / best_vec,
        best_vs_per_combination=best_jax / per_comb,
        targets=dict(vs_per_combination=1e4, vs_vectorised=10.0),
        memory_increase_ratio=mem[-1]["rss_increase_mib"] / max(mem[-2]["rss_increase_mib"], 1e-9),
    )
    print()
    print(_table(rows))
    print()
    print(_mem_table(mem))
    print()
    print(
        f"best JAX {best_jax:.3g} run-steps/s; best NumPy vectorised {best_vec:.3g}; "
        f"NumPy per-combination {per_comb:.3g}: "
        f"best/best {summary['best_vs_best_vectorised']:.2f}x "
        f"(target 10x), vs per-combination {summary['best_vs_per_combination']:.0f}x "
        f"(target 10000x); NumPy vs JAX max rel diff {check['max_rel_all_batches']:.1e}"
    )
    out = args.out or HERE / "results" / f"throughput_{host}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = dict(
        info=info, batches=rows, agreement=check, memory=mem, summary=summary, quick=args.quick
    )
    out.write_text(json.dumps(payload, indent=2, default=float) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
