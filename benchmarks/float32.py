"""float32 against float64: throughput and metric error of the GTM closed loop (issue 10 item 6).

JAX's precision is fixed when it starts, so each precision runs in a child process of this script
(``HAFC_JAX_X64=0`` asks the package for float32; the default is float64). Each child compiles
the batched loop ahead of time, times it (median of repeats, CPU process time and wall time) and
saves its metrics; the parent reports the float32/float64 throughput ratio and the relative
error of every metric against float64, per law. The trims and linear models come from the
float64 cache in both (``hafc_jax.cache``), so the difference is the loop's arithmetic alone.

    python benchmarks/float32.py            # B = 256, 2 s, direct and hybrid RLS
    python benchmarks/float32.py --quick    # direct law, B = 32, 1.5 s (CI smoke; doublet at 1 s)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CONFIG = HERE.parent / "configs" / "gtm_damaged_wing.toml"
LAWS = {"direct": {}, "hybrid_rls": {"indirect": "rls", "r": 100.0}}
METRICS = ("ise", "max_abs_error", "hf_fraction", "weight_norm_final", "status")


def child(out: str, law: str, batch: int, duration: float, repeats: int) -> None:
    import jax
    import jax.numpy as jnp

    import hafc_jax
    from hafc_jax.closed_loop import compiled_batch, default_params, inputs, load_config
    from hafc_jax.closed_loop._params import RunParams

    hafc_jax.enable_x64()
    config = load_config(CONFIG, overrides={"duration_s": duration, **LAWS[law]})
    base = default_params(config)
    leaves = {k: jnp.full((batch,), v, dtype=v.dtype) for k, v in base._asdict().items()}
    leaves.update(
        dict.fromkeys(
            ("gamma_p", "gamma_q", "gamma_r"),
            jnp.asarray(np.logspace(0.0, np.log10(3e3), batch), dtype=base.gamma_q.dtype),
        )
    )
    leaves.update(
        dict.fromkeys(
            ("mu_p", "mu_q", "mu_r"),
            jnp.asarray(np.where(np.arange(batch) % 2 == 0, 0.0, 0.1), base.mu_q.dtype),
        )
    )
    params = RunParams(**leaves)
    args = inputs(config, params)
    fn = compiled_batch(config)  # one call on the whole batch
    exe = fn.lower(*args[:2], params, args[2]).compile()
    cpu, wall = [], []
    for _ in range(repeats):
        t0, w0 = time.process_time(), time.perf_counter()
        traj = jax.block_until_ready(exe(*args[:2], params, args[2]))
        cpu.append(time.process_time() - t0)
        wall.append(time.perf_counter() - w0)
    m = traj.metrics
    np.savez(
        out,
        cpu=np.array(cpu),
        wall=np.array(wall),
        dtype=str(traj.final.W.dtype),
        steps=config.n_steps,
        **{k: np.asarray(getattr(m, k), dtype=np.float64) for k in METRICS},
    )


def _run_child(law, batch, duration, repeats, x64: bool) -> dict:
    env = dict(os.environ, HAFC_JAX_X64="1" if x64 else "0", JAX_ENABLE_X64="1" if x64 else "0")
    env["HAFC_JAX_DEVICES"] = "1"
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "r.npz")
        cmd = [sys.executable, __file__, "--child", out, law, str(batch), str(duration)]
        subprocess.run(cmd + [str(repeats)], check=True, env=env)
        with np.load(out) as z:
            return {k: z[k] for k in z.files}


def _rel_err(a: np.ndarray, ref: np.ndarray) -> float:
    """Largest relative error over the runs that finished in both precisions. Per-axis metrics
    are taken on the pitch axis (the commanded one): the regulated roll and yaw axes carry
    errors of ~1e-20 in float64, against which any float32 value is a huge relative error."""
    if a.ndim == 2:
        a, ref = a[:, 1], ref[:, 1]
    ok = np.isfinite(ref) & np.isfinite(a) & (ref != 0)
    if not ok.any():
        return float("nan")
    return float(np.max(np.abs(a[ok] - ref[ok]) / np.abs(ref[ok])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="B = 32, 1.5 s, 2 repeats")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(HERE / "results" / f"float32_{platform.node()}.json"))
    ap.add_argument("--child", nargs=5, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        out, law, batch, duration, repeats = a.child
        child(out, law, int(batch), float(duration), int(repeats))
        return 0
    if a.quick:
        a.batch, a.duration, a.repeats = 32, 1.5, 2
    load0 = os.getloadavg()
    rows = []
    for law in ["direct"] if a.quick else LAWS:
        r64 = _run_child(law, a.batch, a.duration, a.repeats, x64=True)
        r32 = _run_child(law, a.batch, a.duration, a.repeats, x64=False)
        steps = int(r64["steps"])
        row = {"law": law, "batch": a.batch, "steps": steps}
        for name, r in (("float64", r64), ("float32", r32)):
            row[f"{name}_dtype"] = str(r["dtype"])
            row[f"{name}_cpu_s"] = float(statistics.median(r["cpu"]))
            row[f"{name}_wall_s"] = float(statistics.median(r["wall"]))
            row[f"{name}_run_steps_per_cpu_s"] = a.batch * steps / row[f"{name}_cpu_s"]
        row["speedup_cpu"] = row["float64_cpu_s"] / row["float32_cpu_s"]
        row["speedup_wall"] = row["float64_wall_s"] / row["float32_wall_s"]
        row["status_differs"] = int(np.sum(r64["status"] != r32["status"]))
        for k in METRICS[:-1]:
            row[f"rel_err_{k}"] = _rel_err(r32[k], r64[k])
        rows.append(row)
        print(
            f"{law:11s} B={a.batch} float64 {row['float64_run_steps_per_cpu_s']:.3e} "
            f"float32 {row['float32_run_steps_per_cpu_s']:.3e} run-steps/CPU-s: "
            f"{row['speedup_cpu']:.2f}x (wall {row['speedup_wall']:.2f}x); max rel. error "
            + ", ".join(f"{k} {row[f'rel_err_{k}']:.1e}" for k in METRICS[:-1])
            + f"; statuses differing {row['status_differs']}",
            flush=True,
        )
    result = {"rows": rows, "load_before": load0, "load_after": os.getloadavg(),
              "machine": platform.platform(), "python": platform.python_version()}  # fmt: skip
    if not a.quick:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(result, indent=1))
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
