"""GTM throughput: the engine on the damaged GTM with the hybrid RLS law against NumPy ports.

Run by hand (not a test)::

    python benchmarks/gtm_throughput.py            # 2 s horizon, B = 1 .. 4096 (tens of minutes
                                                   # on 2 busy cores)
    python benchmarks/gtm_throughput.py --quick    # B = 1, 16 over 0.6 s: the CI smoke run
                                                   # (under a minute where a compile takes
                                                   # about 10 s)

In one process, on configs/gtm_damaged_wing.toml with ``indirect = "rls"`` (direct law (15) with
e-modification + the RLS indirect law (22)-(24) revising the inversion model, first-order
actuators; tests/reference/numpy_port/gtm.py says what the port implements):

1. The engine, ``hafc_jax.closed_loop.compiled_batch(config)`` for each batch size: lowered and
   compiled ahead of time (compile time reported on its own), then the median of ``--repeats``
   runs of the compiled function, each ended by ``block_until_ready``.
2. NumPy vectorised (tests/reference/numpy_port/gtm.py: the same RK4 step on a leading batch axis, a
   Python loop over steps only): median of the same repeats (fewer where one run is long: the
   count is recorded).
3. NumPy per-combination (the same code on one combination's arrays): the median of a few single
   runs is the cost of one run; a batch costs that times the batch size (extrapolated, marked).
4. Agreement: the NumPy batch's metrics and final weights against the engine's, as
   |port - engine| / (|engine| + max |engine| of that metric) (tests/test_benchmark_gtm_port.py
   asserts 1e-9 on a short horizon), and the statuses equal.
5. Counted flops: XLA's cost analysis (``compiled.cost_analysis()``) of the engine's
   ``_loop.vector_field`` vmapped over a batch of loop states and compiled alone (flops per
   evaluation per combination; four evaluations a step), and of the whole compiled run; the
   achieved rate at the engine's best batch against an fp64 GEMM peak measured here (a NumPy
   2000^3 matmul, median of 3).

Grid: gamma log-spaced 1 .. 1e3, R(0) = r I cycling over 0, 1, 10, 100, 1000, mu alternating 0
and 0.1, lam cycling (no effect on RLS, as in the engine): every combination different.
Prints a table and writes JSON to benchmarks/results/gtm_throughput_<host>.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "reference"))  # the NumPy port


def _devices_from_argv(argv) -> None:
    """Before JAX starts: host devices as ``hafc`` asks for them (one per core, or
    ``--devices N``), so that the engine measured is the one the CLI runs."""
    from hafc_jax.host_devices import host_devices_env

    if "--devices" in argv:
        i = argv.index("--devices")
        if i + 1 < len(argv):
            os.environ.setdefault("HAFC_JAX_DEVICES", argv[i + 1])
    os.environ.update(host_devices_env())


if __name__ == "__main__":
    _devices_from_argv(sys.argv[1:])

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy_port as ng  # noqa: E402  (tests/reference/numpy_port, the GTM plant)

import hafc_jax  # noqa: E402
from hafc_jax.closed_loop import (  # noqa: E402
    RunParams,
    build,
    compiled_batch,
    default_params,
    inputs,
    load_config,
    simulate_batch,
)
from hafc_jax.closed_loop._devices import batch_devices, chunk_rows, pad_rows  # noqa: E402

hafc_jax.enable_x64()  # float64 unless HAFC_JAX_X64=0

CONFIG = ROOT / "configs" / "gtm_damaged_wing.toml"
TARGETS = dict(
    vs_vectorised=10.0,  # best batch vs the vectorised port at its best
    vs_per_combination=3000.0,
    flatness_64_to_4096=1.5,  # run-step cost at B = 4096 over B = 64
    flop_fraction_of_gemm=0.25,
)
R_VALUES = np.array([0.0, 1.0, 10.0, 100.0, 1000.0])


def _git_state() -> dict:
    """The commit measured and the package files that differ from it (work in progress)."""
    import subprocess

    def git(*a):
        r = subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True, check=False)
        return r.stdout.strip() if r.returncode == 0 else None

    dirty = git("status", "--porcelain", "--", "hafc_jax")
    return dict(commit=git("rev-parse", "HEAD"), package_changes=(dirty or "").splitlines())


def batch_params(config, n: int) -> RunParams:
    """Every combination different: gamma, r, mu, lam spread over the batch."""
    base = default_params(config)
    i = np.arange(n)
    gamma = np.logspace(0.0, 3.0, n) if n > 1 else np.array([1e2])
    r = R_VALUES[i % len(R_VALUES)] if n > 1 else np.array([10.0])
    mu = np.where(i % 2 == 0, 0.0, 0.1)
    lam = np.where(i % 3 == 0, 0.0, 1.0)
    leaves = {k: jnp.full((n,), v, dtype=v.dtype) for k, v in base._asdict().items()}
    leaves.update(r=jnp.asarray(r))
    for stem, v in (("gamma", gamma), ("mu", mu), ("lam", lam)):  # per axis: the three alike
        leaves.update(dict.fromkeys((f"{stem}_p", f"{stem}_q", f"{stem}_r"), jnp.asarray(v)))
    return RunParams(**leaves)


def _median_time(fn, repeats: int) -> tuple[float, list[float], object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def _engine_value(traj, name):
    if name in ("W", "Phi"):
        return getattr(traj.final, name)
    return getattr(traj.metrics, name)


def agreement(port: dict, traj) -> dict:
    """Worst |port - engine| / (|engine| + max|engine|) over every metric and weight, and
    whether the statuses are equal."""
    worst, where = 0.0, ""
    for name, v in port.items():
        ref = np.asarray(_engine_value(traj, name), float)
        v = np.asarray(v, float)
        same = (ref == v) | (np.isnan(ref) & np.isnan(v))
        fin = np.isfinite(ref)
        scale = float(np.max(np.abs(ref[fin]), initial=0.0))
        with np.errstate(invalid="ignore"):
            d = np.where(same, 0.0, np.abs(v - ref) / (np.abs(ref) + max(scale, 1e-300)))
        d = np.nan_to_num(d, nan=np.inf)
        if float(np.max(d, initial=0.0)) > worst:
            worst, where = float(np.max(d)), name
    status_equal = bool(np.array_equal(port["status"], np.asarray(traj.metrics.status)))
    return dict(max_rel=worst, worst_metric=where, status_equal=status_equal)


def gemm_peak(n: int = 2000, repeats: int = 3) -> dict:
    a = np.random.default_rng(0).standard_normal((n, n))
    b = np.random.default_rng(1).standard_normal((n, n))
    a @ b  # warm-up (threads, pages)
    t, times, _ = _median_time(lambda: a @ b, repeats)
    return dict(n=n, seconds=t, times_s=times, gflops=2.0 * n**3 / t / 1e9)


def _flops(compiled) -> float | None:
    ca = compiled.cost_analysis()
    if isinstance(ca, list | tuple):
        ca = ca[0] if ca else {}
    return None if ca is None or "flops" not in ca else float(ca["flops"])


def vector_field_flops(config, batch: int) -> dict:
    """XLA's counted flops of the engine's vector field, vmapped over ``batch`` loop states."""
    from hafc_jax.closed_loop import _controller, _loop, resolve, structure
    from hafc_jax.closed_loop._simulate import plant_of

    s = structure(config)
    plant = plant_of(s)
    params = resolve(config, default_params(config, gamma=1e2, r=10.0))
    consts = _controller.constants(params, s)
    z0 = _loop.initial_state(s, plant, params)
    zb = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (batch,) + a.shape), z0)
    ctx = _loop.StepContext(
        t_step=jnp.asarray(0.0),
        command=jnp.asarray([0.0, 0.05, 0.0]),
        damage_on=jnp.asarray(1.0),
        noise=jnp.zeros(3),
        buffer=jnp.zeros((s.delay_buffer_len, 3)),
        u_step=jnp.zeros(3),
        in_window=jnp.asarray(1.0),
        gust_noise=jnp.zeros(0),  # no turbulence
    )

    def f(z):
        return _loop.vector_field(s, plant, params, consts, z, jnp.asarray(0.0), ctx, True)

    compiled = jax.jit(jax.vmap(f)).lower(zb).compile()
    total = _flops(compiled)
    return dict(
        batch=batch,
        flops_total=total,
        flops_per_evaluation_per_combination=None if total is None else total / batch,
    )


def bench(config, batches, repeats, single_runs, port_budget_s) -> tuple[list[dict], dict]:
    model = ng.port_model(config)
    steps = config.n_steps

    p1 = jax.tree_util.tree_map(lambda a: a[0], batch_params(config, 1))
    with np.errstate(all="ignore"):
        t_single, single_times, _ = _median_time(
            lambda: ng.simulate_single(config, model, p1), single_runs
        )
    print(f"  NumPy per-combination: one run {t_single:.2f} s ({steps} steps)", flush=True)
    rows, extra = [], {}
    devices = batch_devices()
    for n in batches:
        params = batch_params(config, n)
        args = inputs(config, params)  # tables, vector leaves, the trims (host side)
        # simulate_batch's compiled chunk (closed_loop/_devices.py: 8 or 64 rows, one program
        # per device), lowered and compiled on its own for the timing and the flop count
        k = chunk_rows(n, len(devices))
        chunk = jax.tree_util.tree_map(lambda x, k=k: pad_rows(x, max(k, len(x)))[:k],
                                       (params, args[2]))  # fmt: skip
        t0 = time.perf_counter()
        lowered = compiled_batch(config).lower(*args[:2], *chunk)
        t_lower = time.perf_counter() - t0
        t0 = time.perf_counter()
        exe = lowered.compile()
        t_compile = time.perf_counter() - t0
        if n == batches[0] or n == max(batches):
            flops = _flops(exe)  # one chunk's; the batch is ceil(n / k) of them
            extra[f"run_flops_counted_B{n}"] = None if flops is None else flops * -(-n // k)

        def run_engine(params=params):  # simulate_batch's path (compiled at the first call)
            return jax.block_until_ready(simulate_batch(config, params))

        run_engine()  # first call: buffers and threads
        t_eng, eng_times, traj = _median_time(run_engine, repeats)
        with np.errstate(all="ignore"):  # frozen diverged runs may overflow in the trial step
            t0 = time.perf_counter()
            port = ng.simulate_vectorised(config, model, params)
            first = time.perf_counter() - t0
            n_more = max(0, min(repeats - 1, int(port_budget_s // max(first, 1e-9))))
            more = []
            if n_more:
                _, more, _ = _median_time(
                    lambda params=params: ng.simulate_vectorised(config, model, params), n_more
                )
        vec_times = [first, *more]
        t_vec = statistics.median(vec_times)
        agree = agreement(port, traj)
        t_per = t_single * n  # extrapolated from single runs
        rows.append(
            dict(
                batch=n,
                steps=steps,
                devices=len(devices),
                engine_lower_s=t_lower,
                engine_compile_s=t_compile,
                engine_run_s=t_eng,
                engine_run_times_s=eng_times,
                numpy_vectorised_s=t_vec,
                numpy_vectorised_times_s=vec_times,
                numpy_per_combination_s=t_per,
                numpy_per_combination_extrapolated=n > 1,
                engine_run_steps_per_s=n * steps / t_eng,
                numpy_vectorised_run_steps_per_s=n * steps / t_vec,
                numpy_per_combination_run_steps_per_s=steps / t_single,
                engine_us_per_run_step=1e6 * t_eng / (n * steps),
                speedup_vs_vectorised_same_batch=t_vec / t_eng,
                speedup_vs_per_combination=t_per / t_eng,
                agreement=agree,
                load_average=os.getloadavg(),
            )
        )
        print(
            f"  batch {n:5d} ({len(devices)} dev): engine {t_eng:8.3f} s "
            f"(compile {t_lower + t_compile:5.1f} s, "
            f"{n * steps / t_eng:9.3g} run-steps/s), numpy vec {t_vec:8.2f} s "
            f"({n * steps / t_vec:9.3g}), per-comb {t_per:9.1f} s (extrap.), "
            f"max rel diff {agree['max_rel']:.1e} ({agree['worst_metric']}), "
            f"status equal {agree['status_equal']}",
            flush=True,
        )
    extra["numpy_single_run_s"] = t_single
    extra["numpy_single_run_times_s"] = single_times
    return rows, extra


def _table(rows) -> str:
    head = (
        "| batch (devices) | engine compile s | engine run s | engine run-steps/s "
        "| engine us/run-step "
        "| NumPy vec s | NumPy vec run-steps/s | NumPy per-comb s (extrap.) | engine / vec "
        "| engine / per-comb | max rel diff | statuses equal |"
    )
    lines = [head, "|" + "---|" * 12]  # batch column: B (devices)
    for r in rows:
        lines.append(
            f"| {r['batch']} ({r['devices']}) | {r['engine_lower_s'] + r['engine_compile_s']:.1f} "
            f"| {r['engine_run_s']:.3f} | {r['engine_run_steps_per_s']:.3g} "
            f"| {r['engine_us_per_run_step']:.2f} "
            f"| {r['numpy_vectorised_s']:.2f} | {r['numpy_vectorised_run_steps_per_s']:.3g} "
            f"| {r['numpy_per_combination_s']:.1f} "
            f"| {r['speedup_vs_vectorised_same_batch']:.2f}x "
            f"| {r['speedup_vs_per_combination']:.0f}x | {r['agreement']['max_rel']:.1e} "
            f"| {r['agreement']['status_equal']} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="B = 1, 16 over 0.6 s: the CI smoke run")
    ap.add_argument("--batches", type=str, default=None, help="comma-separated batch sizes")
    ap.add_argument(
        "--duration", type=float, default=None, help="horizon, s (default 2, quick 0.6)"
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--port-budget", type=float, default=120.0,
        help="seconds of further NumPy vectorised repeats per batch after the first run",
    )  # fmt: skip
    ap.add_argument(
        "--devices", type=int, default=None,
        help="host devices the engine splits a batch over (default: hafc's, one per core)",
    )  # fmt: skip
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    batches = [1, 16] if args.quick else [1, 16, 64, 256, 1024, 4096]
    if args.batches:
        try:
            batches = [int(b) for b in args.batches.split(",")]
        except ValueError:
            ap.error(f"--batches wants comma-separated integers, got {args.batches!r}")
        if any(b < 1 for b in batches):
            ap.error("--batches: every batch size must be >= 1")
    duration = args.duration or (0.6 if args.quick else 2.0)
    repeats = 2 if args.quick else args.repeats
    if not duration > 0:
        ap.error(f"--duration must be > 0, got {duration}")
    # the doublet starts at 1 s by default: start it early so that a short horizon adapts
    overrides = {
        "indirect": "rls",
        "duration_s": duration,
        "doublet_start_s": min(0.2, duration / 6),
        "doublet_half_period_s": min(0.5, duration / 3),
    }
    config = load_config(CONFIG, overrides)

    host = socket.gethostname()
    info = dict(
        host=host,
        platform=platform.platform(),
        python=platform.python_version(),
        numpy=np.__version__,
        jax=jax.__version__,
        jaxlib=getattr(__import__("jaxlib"), "__version__", None),
        backend=jax.default_backend(),
        devices=[str(d) for d in jax.devices()],
        batch_devices=len(batch_devices()),
        cpu_count=os.cpu_count(),
        load_average_start=os.getloadavg(),
        x64=bool(jax.config.jax_enable_x64),
        config=str(CONFIG.relative_to(ROOT)),
        overrides=overrides,
        dt=config.dt,
        steps=config.n_steps,
        repeats=repeats,
        git=_git_state(),
    )
    print(
        f"{host}: jax {jax.__version__} on {jax.default_backend()} ({os.cpu_count()} CPUs, "
        f"load {info['load_average_start'][0]:.1f}), x64={info['x64']}, "
        f"{config.n_steps} steps of {config.dt} s, hybrid RLS on the damaged GTM",
        flush=True,
    )
    t0 = time.perf_counter()
    build(config)  # trim + linearise: host set-up, not part of any timing
    info["build_s"] = time.perf_counter() - t0

    peak_before = gemm_peak()
    print(f"  fp64 GEMM (numpy 2000^3): {peak_before['gflops']:.1f} GFLOP/s", flush=True)
    rows, extra = bench(config, batches, repeats, 1 if args.quick else 3, args.port_budget)
    vf = vector_field_flops(config, 256 if not args.quick else 64)
    peak_after = gemm_peak()
    info["load_average_end"] = os.getloadavg()

    best = max(rows, key=lambda r: r["engine_run_steps_per_s"])
    best_vec = max(rows, key=lambda r: r["numpy_vectorised_run_steps_per_s"])
    per_comb = rows[0]["numpy_per_combination_run_steps_per_s"]
    by_batch = {r["batch"]: r for r in rows}
    flat = None
    if 64 in by_batch and 4096 in by_batch:
        flat = by_batch[4096]["engine_us_per_run_step"] / by_batch[64]["engine_us_per_run_step"]
    peak = max(peak_before["gflops"], peak_after["gflops"])
    fpe = vf["flops_per_evaluation_per_combination"]
    achieved = None if fpe is None else 4.0 * fpe * best["engine_run_steps_per_s"] / 1e9
    summary = dict(
        best_engine_batch=best["batch"],
        best_engine_run_steps_per_s=best["engine_run_steps_per_s"],
        best_numpy_vectorised_batch=best_vec["batch"],
        best_numpy_vectorised_run_steps_per_s=best_vec["numpy_vectorised_run_steps_per_s"],
        numpy_per_combination_run_steps_per_s=per_comb,
        best_vs_best_vectorised=best["engine_run_steps_per_s"]
        / best_vec["numpy_vectorised_run_steps_per_s"],
        best_vs_per_combination=best["engine_run_steps_per_s"] / per_comb,
        run_step_cost_4096_over_64=flat,
        flops_per_vector_field_evaluation_per_combination=fpe,
        achieved_gflops_at_best_batch=achieved,
        gemm_peak_gflops=peak,
        flop_fraction_of_gemm=None if achieved is None else achieved / peak,
        max_rel_diff_all_batches=max(r["agreement"]["max_rel"] for r in rows),
        statuses_equal_all_batches=all(r["agreement"]["status_equal"] for r in rows),
        targets=TARGETS,
    )
    print()
    print(_table(rows))
    print()
    flat_txt = "n/a (needs B = 64 and 4096)" if flat is None else f"{flat:.2f}x"
    frac = summary["flop_fraction_of_gemm"]
    print(
        f"best engine {best['engine_run_steps_per_s']:.3g} run-steps/s (B = {best['batch']}); "
        f"best NumPy vectorised {best_vec['numpy_vectorised_run_steps_per_s']:.3g} "
        f"(B = {best_vec['batch']}); NumPy per-combination {per_comb:.3g}\n"
        f"  best/best {summary['best_vs_best_vectorised']:.2f}x (target 10x); "
        f"vs per-combination {summary['best_vs_per_combination']:.0f}x (target 3000x); "
        f"run-step cost B=4096 / B=64: {flat_txt} (target <= 1.5x)\n"
        f"  XLA counts {fpe:.4g} flops per vector-field evaluation per combination: "
        f"{achieved:.3g} GFLOP/s at the best batch, {100 * frac:.1f}% of the fp64 GEMM peak "
        f"{peak:.1f} GFLOP/s (target 25%)\n"
        f"  NumPy vs engine max rel diff {summary['max_rel_diff_all_batches']:.1e}, statuses "
        f"equal: {summary['statuses_equal_all_batches']}; load {info['load_average_start']} -> "
        f"{info['load_average_end']}"
    )
    out = args.out or HERE / "results" / f"gtm_throughput_{host}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = dict(
        info=info,
        batches=rows,
        vector_field_cost=vf,
        run_cost_counted=extra,
        gemm=dict(before=peak_before, after=peak_after),
        summary=summary,
        quick=args.quick,
    )
    out.write_text(json.dumps(payload, indent=2, default=float) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
