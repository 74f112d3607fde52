"""Device scaling: one batch of GTM runs on 1 and on 2 host devices, and XLA's threading.

Run by hand (not a test)::

    python benchmarks/device_scaling.py            # several minutes on 2 busy cores
    python benchmarks/device_scaling.py --quick    # under a minute (CI smoke run)

JAX reads its device count once, when it starts, so every variant runs in its own child
process (this script with ``--child``); the parent starts them one after the other, collects
their JSON and compares their outputs. The variants:

- ``1dev``: one host device, XLA's default threading (the baseline), ``simulate_batch``'s
  path: the batch as two half-batch blocks in turn (``closed_loop._devices.run_blocks``);
- ``1dev-whole``: one device, one call on the whole batch (no blocks): what the blocks cost
  on one device; its last bits may differ (the block is the unit the numbers depend on);
- ``1dev-1core``: one device pinned to one core (``sched_setaffinity``): what XLA's own
  intra-op threading buys on the baseline;
- ``1dev-eigen1``: one device with ``--xla_cpu_multi_thread_eigen=false``;
- ``2dev``: two host devices (``JAX_NUM_CPU_DEVICES=2``, the same as
  ``--xla_force_host_platform_device_count=2``), the batch split by ``simulate_batch``'s
  ``shard_map`` (``hafc_jax/closed_loop/_devices.py``), one half-batch block per device;
- ``2dev-gspmd``: two devices, the plain vmapped jit with the batch sharded by
  ``NamedSharding`` in and out (XLA's SPMD partitioner instead of ``shard_map``);
- ``2dev-eigen1``: two devices with Eigen's threading off.

Configs: configs/gtm_damaged_wing.toml (damage case 4, 100 kt, 1000 ft) over a 2 s horizon
(0.5 s with ``--quick``), the direct law alone and the hybrid direct + RLS law
(``indirect = "rls"``), at B = 256 and 1024 runs (a spread of learning rates, some of which
diverge, so status codes and NaN patterns are compared too). Per variant, config and batch:
lower + compile timed on its own, then the median of ``--repeats`` runs of the compiled
function (each ended by ``block_until_ready``). Every output leaf (metrics, final weights,
histories) of every variant is compared byte for byte with ``1dev``'s; the exit status is 1
unless every variant on ``simulate_batch``'s path (all but ``1dev-whole`` and ``2dev-gspmd``)
is equal.

Every "vs 1dev" ratio is a time of ``1dev`` over the variant's, the same batch, run minutes
apart in another process: on a shared machine the load moves in between, so the load average
is recorded before and after each child. The ``2dev`` child also runs the one-device path in
its own process, alternating call by call with the split one (``same_process_1dev``: the
ratio of the two under the same load, and a bitwise check). "cores busy" is the process's CPU
time (all threads) over the wall time of a call: about 1 for one core kept busy, 2 for two.
"parallel capacity" (before each child) is 2 x the time of one pure-Python spin over the time
of two at once in two processes: about 2 on an idle 2-core machine, about 1 when other users
hold a core; no 2-device speed-up above it can be measured at that moment.
Prints a table and writes JSON to benchmarks/results/device_scaling_<host>.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CONFIG = ROOT / "configs" / "gtm_damaged_wing.toml"

CONFIGS = {
    "direct": {},
    "hybrid_rls": {"indirect": "rls"},
}
# name: (host devices, extra XLA flags, pin to one core, partitioning)
VARIANTS = {
    "1dev": (1, "", False, "shard_map"),
    "1dev-whole": (1, "", False, "whole"),
    "1dev-1core": (1, "", True, "shard_map"),
    "1dev-eigen1": (1, "--xla_cpu_multi_thread_eigen=false", False, "shard_map"),
    "2dev": (2, "", False, "shard_map"),
    "2dev-gspmd": (2, "", False, "gspmd"),
    "2dev-eigen1": (2, "--xla_cpu_multi_thread_eigen=false", False, "shard_map"),
}
BASELINE = "1dev"


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _spin(n: int) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i
    return time.perf_counter() - t0


def parallel_capacity(n: int = 5_000_000) -> float:
    """How many cores two busy processes get now: 2 x (one spin alone) / (two at once). About
    2 on an idle 2-core machine, about 1 when the other users keep a core busy: the ceiling
    of any 2-device speed-up measured at that moment."""
    import multiprocessing as mp

    alone = min(_spin(n) for _ in range(2))
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        pool.map(_spin, [n // 10, n // 10])  # start-up outside the timing
        t0 = time.perf_counter()
        pool.map(_spin, [n, n])
        both = time.perf_counter() - t0
    return round(2 * alone / both, 2)


# ----------------------------------------------------------------------------- child process


def batch_params(config, n: int):
    """A spread of learning rates (gamma 1 .. 1e4, the RLS R 0.1 .. 1e3 reversed), the rest
    the config's: the high gammas diverge, so statuses and NaN patterns differ across rows."""
    import jax.numpy as jnp

    from hafc_jax.closed_loop import default_params

    base = default_params(config)
    leaves = {k: jnp.full((n,), v, dtype=v.dtype) for k, v in base._asdict().items()}
    leaves["gamma"] = jnp.asarray(np.logspace(0.0, 4.0, n))
    leaves["r"] = jnp.asarray(np.logspace(3.0, -1.0, n))
    return type(base)(**leaves)


def _gspmd(s, devices):
    """The vmapped run jitted with the batch sharded in and out, no shard_map."""
    import functools

    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from hafc_jax.closed_loop._simulate import _run_condition, plant_of

    fn = jax.vmap(functools.partial(_run_condition, s, plant_of(s)), in_axes=(None, None, 0, 0))
    mesh = Mesh(np.asarray(devices, dtype=object), ("batch",))
    r, b = NamedSharding(mesh, PartitionSpec()), NamedSharding(mesh, PartitionSpec("batch"))
    return jax.jit(fn, in_shardings=(r, r, b, b), out_shardings=b)


def child(job: dict) -> dict:
    if job["pin"]:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import jax

    import hafc_jax
    from hafc_jax.cache import enable_compilation_cache
    from hafc_jax.closed_loop import compiled_batch, inputs, load_config, structure
    from hafc_jax.closed_loop._devices import batch_blocks, batch_devices, run_blocks

    hafc_jax.enable_x64()
    enable_compilation_cache()
    devices = batch_devices()
    assert len(devices) == job["devices"], (devices, job["devices"])
    out_dir = Path(job["out_dir"])
    rows = []
    for name in job["configs"]:
        config = load_config(CONFIG, {"duration_s": job["duration"], **CONFIGS[name]})
        s = structure(config)
        fn = _gspmd(s, devices) if job["partition"] == "gspmd" else compiled_batch(s, devices)
        for n in job["batches"]:
            params = batch_params(config, n)
            t0 = time.perf_counter()
            tables, vectors, cn = inputs(config, params)  # the trim (cached on disk)
            t_inputs = time.perf_counter() - t0
            # simulate_batch's path (run_blocks: lcm(devices, 2) equal blocks, one per device
            # a call), or one call on the whole batch ("whole", "gspmd")
            blocked = job["partition"] == "shard_map"
            rows_per_call = n // batch_blocks(len(devices)) * len(devices) if blocked else n
            part = jax.tree_util.tree_map(lambda x, r=rows_per_call: x[:r], (params, cn))
            t0 = time.perf_counter()
            exe = fn.lower(tables, vectors, *part).compile()
            t_compile = time.perf_counter() - t0

            def call(exe=exe, blocked=blocked, params=params, cn=cn, tables=tables, v=vectors):
                if blocked:
                    return run_blocks(exe, len(devices), (tables, v), (params, cn))
                return exe(tables, v, params, cn)

            side = None
            if job.get("side_by_side") and blocked and len(devices) > 1:
                # the one-device path in this process, timed alternately with the split one:
                # both see the same load (the ratio the project's benchmarks report)
                one = compiled_batch(s, devices[:1])
                r1 = n // batch_blocks(1)
                half = jax.tree_util.tree_map(lambda x, r=r1: x[:r], part)
                t0 = time.perf_counter()
                exe1 = one.lower(tables, vectors, *half).compile()
                side = dict(compile_s=time.perf_counter() - t0, run_times_s=[])

                def call1(exe1=exe1, params=params, cn=cn, tables=tables, v=vectors):
                    return run_blocks(exe1, 1, (tables, v), (params, cn))

                ref = jax.block_until_ready(call1())
            # process CPU time (all threads) over wall time: the cores a call kept busy
            times, cores, traj = [], [], None
            for _ in range(job["repeats"]):
                if side is not None:
                    t0, c0 = time.perf_counter(), time.process_time()
                    jax.block_until_ready(call1())
                    side["run_times_s"].append(time.perf_counter() - t0)
                    side.setdefault("cores_busy", []).append(
                        (time.process_time() - c0) / side["run_times_s"][-1]
                    )
                t0, c0 = time.perf_counter(), time.process_time()
                traj = jax.block_until_ready(call())
                times.append(time.perf_counter() - t0)
                cores.append((time.process_time() - c0) / times[-1])
            if side is not None:
                side["run_s"] = statistics.median(side["run_times_s"])
                side["cores_busy"] = statistics.median(side["cores_busy"])
                side["ratio"] = statistics.median(
                    a / b for a, b in zip(side["run_times_s"], times, strict=True)
                )
                side["bitwise_equal"] = all(
                    np.asarray(a).tobytes() == np.asarray(b).tobytes()
                    for a, b in zip(
                        jax.tree_util.tree_leaves(jax.device_get(ref)),
                        jax.tree_util.tree_leaves(jax.device_get(traj)),
                        strict=True,
                    )
                )
            leaves = jax.tree_util.tree_flatten_with_path(jax.device_get(traj))[0]
            arrays = {jax.tree_util.keystr(p): np.asarray(v) for p, v in leaves}
            path = out_dir / f"{job['variant']}_{name}_{n}.npz"
            np.savez(path, **arrays)
            t_run = statistics.median(times)
            rows.append(
                dict(
                    config=name,
                    batch=n,
                    steps=s.n_steps,
                    rows_per_call=rows_per_call,
                    inputs_s=t_inputs,
                    compile_s=t_compile,
                    run_s=t_run,
                    run_times_s=times,
                    run_steps_per_s=n * s.n_steps / t_run,
                    cores_busy=statistics.median(cores),
                    n_diverged=int(np.sum(np.asarray(traj.metrics.status) != 0)),
                    outputs=str(path),
                    same_process_1dev=side,
                )
            )
    return dict(
        devices=[str(d) for d in devices],
        affinity=sorted(os.sched_getaffinity(0)),
        xla_flags=os.environ.get("XLA_FLAGS", ""),
        rows=rows,
    )


# ---------------------------------------------------------------------------- parent process


def run_child(variant: str, job: dict) -> dict:
    n_dev, flags, pin, partition = VARIANTS[variant]
    job = dict(job, variant=variant, devices=n_dev, pin=pin, partition=partition)
    env = dict(os.environ)
    env["JAX_NUM_CPU_DEVICES"] = str(n_dev)
    env["HAFC_JAX_DEVICES"] = str(n_dev)
    env["XLA_FLAGS"] = " ".join(x for x in (env.get("XLA_FLAGS", ""), flags) if x)
    env.setdefault("JAX_PLATFORMS", "cpu")
    with tempfile.NamedTemporaryFile("r", suffix=".json") as fh:
        capacity = parallel_capacity()
        before = load()
        t0 = time.perf_counter()
        cmd = [sys.executable, __file__, "--child", json.dumps(job), "--child-out", fh.name]
        try:
            proc = subprocess.run(
                cmd, env=env, capture_output=True, text=True, timeout=job["timeout"]
            )
        except subprocess.TimeoutExpired:
            raise SystemExit(
                f"variant {variant} still running after {job['timeout']} s (a hang: see "
                "docs/design.md on custom calls and host devices)"
            ) from None
        wall = time.perf_counter() - t0
        if proc.returncode:
            sys.stderr.write(proc.stdout + proc.stderr)
            raise SystemExit(f"variant {variant} failed (exit {proc.returncode})")
        result = json.loads(Path(fh.name).read_text())
    result.update(
        variant=variant,
        wall_s=wall,
        load_before=before,
        load_after=load(),
        parallel_capacity_before=capacity,
    )
    return result


def _bitwise_equal(a_path: str, b_path: str) -> tuple[bool, list[str]]:
    """Every array of two .npz files byte for byte (NaN payloads, signed zeros, statuses)."""
    a, b = np.load(a_path), np.load(b_path)
    bad = sorted(set(a.files) ^ set(b.files))
    for k in sorted(set(a.files) & set(b.files)):
        x, y = a[k], b[k]
        if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes():
            bad.append(k)
    return not bad, bad


def _table(results: dict, configs, batches) -> str:
    lines = [
        "| config | B | variant | run s | run-steps/s | vs 1dev | cores busy | compile s "
        "| bitwise = 1dev | load before/after | parallel capacity |",
        "|" + "---|" * 11,
    ]
    for c in configs:
        for n in batches:
            base = _row(results[BASELINE], c, n)
            for v, res in results.items():
                r = _row(res, c, n)
                lines.append(
                    f"| {c} | {n} | {v} | {r['run_s']:.3f} | {r['run_steps_per_s']:.3g} "
                    f"| {base['run_s'] / r['run_s']:.2f}x | {r['cores_busy']:.2f} "
                    f"| {r['compile_s']:.1f} "
                    f"| {'yes' if r.get('bitwise_equal_baseline', True) else 'NO'} "
                    f"| {res['load_before'][0]:.1f}/{res['load_after'][0]:.1f} "
                    f"| {res['parallel_capacity_before']:.2f} |"
                )
    return "\n".join(lines)


def _row(result: dict, config: str, n: int) -> dict:
    return next(r for r in result["rows"] if r["config"] == config and r["batch"] == n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="direct law, B = 256, 0.5 s, 1 vs 2")
    ap.add_argument("--batches", type=str, default=None, help="comma-separated batch sizes")
    ap.add_argument("--duration", type=float, default=None, help="horizon, s")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--variants", type=str, default=None, help=f"of {', '.join(VARIANTS)}")
    ap.add_argument("--configs", type=str, default=None, help=f"of {', '.join(CONFIGS)}")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--timeout", type=float, default=1200.0, help="per child process, s")
    ap.add_argument("--child", type=str, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child-out", type=str, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        Path(args.child_out).write_text(json.dumps(child(json.loads(args.child))))
        return 0

    batches = [256] if args.quick else [256, 1024]
    if args.batches:
        batches = [int(b) for b in args.batches.split(",")]
    if any(n % 2 for n in batches):
        ap.error("batch sizes must be even (split over 2 devices)")
    variants = ["1dev", "2dev"] if args.quick else list(VARIANTS)
    if args.variants:
        variants = args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {', '.join(unknown)}; choose from {', '.join(VARIANTS)}")
    if BASELINE not in variants:
        variants.insert(0, BASELINE)
    configs = ["direct"] if args.quick else list(CONFIGS)
    if args.configs:
        configs = args.configs.split(",")
    if any(c not in CONFIGS for c in configs):
        ap.error(f"configs are {', '.join(CONFIGS)}")
    duration = args.duration or (0.5 if args.quick else 2.0)
    repeats = args.repeats or (2 if args.quick else 3)

    host = socket.gethostname()
    info = dict(
        host=host,
        parallel_capacity_start=parallel_capacity(),
        platform=platform.platform(),
        python=platform.python_version(),
        cpu_count=os.cpu_count(),
        affinity=sorted(os.sched_getaffinity(0)),
        load_average_start=load(),
        config=str(CONFIG.relative_to(ROOT)),
        configs={c: CONFIGS[c] for c in configs},
        duration_s=duration,
        batches=batches,
        repeats=repeats,
        variants={v: VARIANTS[v] for v in variants},
        quick=args.quick,
    )
    print(
        f"{host}: {os.cpu_count()} CPUs, load {info['load_average_start']}; "
        f"{', '.join(configs)} over {duration} s at B = {batches}; variants {', '.join(variants)}",
        flush=True,
    )
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        job = dict(
            configs=configs,
            batches=batches,
            duration=duration,
            repeats=repeats,
            out_dir=tmp,
            timeout=args.timeout,
            side_by_side=True,
        )
        for v in variants:
            res = run_child(v, job)
            results[v] = res
            for r in res["rows"]:
                print(
                    f"  {v:12s} {r['config']:10s} B={r['batch']:5d}: run {r['run_s']:.3f} s "
                    f"({r['run_steps_per_s']:.3g} run-steps/s), compile {r['compile_s']:.1f} s; "
                    f"load {res['load_before'][0]:.1f} -> {res['load_after'][0]:.1f}",
                    flush=True,
                )
                side = r.get("same_process_1dev")
                if side:
                    print(
                        f"  {'':12s} same process, alternating: 1 device {side['run_s']:.3f} s, "
                        f"ratio {side['ratio']:.2f}x, cores busy {side['cores_busy']:.2f} vs "
                        f"{r['cores_busy']:.2f}, bitwise equal {side['bitwise_equal']}",
                        flush=True,
                    )
        all_equal = True
        for res in results.values():
            for r in res["rows"]:
                base = _row(results[BASELINE], r["config"], r["batch"])
                eq, bad = _bitwise_equal(base["outputs"], r["outputs"])
                r["bitwise_equal_baseline"] = eq
                r["differing_leaves"] = bad
                if VARIANTS[res["variant"]][3] == "shard_map":  # the simulate_batch path
                    all_equal &= eq
                r["speedup_vs_baseline"] = base["run_s"] / r["run_s"]
        for res in results.values():
            for r in res["rows"]:
                r.pop("outputs")
    info["load_average_end"] = load()
    info["parallel_capacity_end"] = parallel_capacity()
    summary = {}
    if "2dev" in results:
        summary["2dev_vs_1dev"] = {
            f"{r['config']}@{r['batch']}": r["speedup_vs_baseline"] for r in results["2dev"]["rows"]
        }
        summary["2dev_vs_1dev_same_process"] = {
            f"{r['config']}@{r['batch']}": r["same_process_1dev"]["ratio"]
            for r in results["2dev"]["rows"]
            if r.get("same_process_1dev")
        }
        summary["target"] = 1.8
        for r in results["2dev"]["rows"]:
            if r.get("same_process_1dev"):
                all_equal &= r["same_process_1dev"]["bitwise_equal"]
    summary["all_bitwise_equal"] = all_equal
    print()
    print(_table(results, configs, batches))
    print()
    print(
        f"2 devices vs 1 (same batch), separate processes: {summary.get('2dev_vs_1dev')}; "
        f"same process, alternating: {summary.get('2dev_vs_1dev_same_process')}; target >= 1.8x; "
        f"outputs bitwise equal to 1dev: {all_equal}; load {info['load_average_start']} -> "
        f"{info['load_average_end']}; parallel capacity {info['parallel_capacity_start']} -> "
        f"{info['parallel_capacity_end']} (2 = both cores free)"
    )
    out = args.out or HERE / "results" / f"device_scaling_{host}.json"
    if args.quick and args.out is None:
        out = out.with_name(f"device_scaling_{host}_quick.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(dict(info=info, results=results, summary=summary), indent=2) + "\n")
    print(f"wrote {out}")
    return 0 if all_equal else 1


if __name__ == "__main__":
    raise SystemExit(main())
