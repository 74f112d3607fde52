"""Cost of a gradient over a forward run, and memory per point, against horizon and batch size.

The damaged GTM (``configs/gtm_damaged_wing.toml``, direct law, dt = 10 ms), the objective the
tuner uses (pitch ISE + divergence terms) and its derivatives with respect to (ln Gamma, mu):

- forward: ``simulate_batch`` (the compiled batched run: metrics and the saved history);
- forward mode: ``tuning.gradient_function(..., mode="forward")`` (``jax.jacfwd``: values,
  Jacobian, metrics);
- reverse mode: the same with ``mode="reverse"`` (``jax.jacrev`` through the scan, every step
  under ``jax.checkpoint``).

Time: the best of 3 calls after compilation, per point. Memory: XLA's own account of the
compiled function (``compiled.memory_analysis()``: temporaries + outputs, i.e. what the call
allocates beyond its arguments), per point. ``nice python benchmarks/gradient_cost.py``
writes benchmarks/results/gradient_cost.json and prints a table.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _timed(f, reps=3):
    import jax

    jax.block_until_ready(f())
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(f())
        best = min(best, time.perf_counter() - t)
    return best


def _memory(jitted, *args):
    m = jitted.lower(*args).compile().memory_analysis()
    return int(m.temp_size_in_bytes + m.output_size_in_bytes)


def measure(T, n):
    import jax.numpy as jnp

    from hafc_jax.closed_loop import (
        compiled_batch,
        default_params,
        inputs,
        load_config,
        stack_params,
        structure,
    )
    from hafc_jax.tuning import Objective
    from hafc_jax.tuning.gradient import gradient_function

    cfg = load_config(ROOT / "configs" / "gtm_damaged_wing.toml", {"duration_s": T})
    s = structure(cfg)
    run = stack_params([default_params(cfg, gamma=1e3, mu=0.01)] * n)
    tables, vectors, cn = inputs(cfg, run)
    fwd = compiled_batch(s)
    out = {"horizon_s": T, "batch": n}
    out["run_s"] = _timed(lambda: fwd(tables, vectors, run, cn)) / n
    out["run_bytes"] = _memory(fwd, tables, vectors, run, cn) / n
    x = jnp.tile(jnp.array([[np.log(1e3), 0.01]]), (n, 1))
    for mode, key in (("forward", "jacfwd"), ("reverse", "jacrev")):
        fn = gradient_function(s, ("gamma", "mu"), ("log", "linear"), ("objective",),
                               Objective(), mode, True)  # fmt: skip
        out[f"{key}_s"] = _timed(lambda fn=fn: fn(x, run, tables, vectors, cn)) / n
        # the compiled chunk of n rows (ChunkedGradient.program: shared arguments first)
        out[f"{key}_bytes"] = _memory(fn.program, tables, vectors, x, run, cn) / n
        out[f"{key}_over_run"] = out[f"{key}_s"] / out["run_s"]
    return out


def main():
    import hafc_jax

    hafc_jax.enable_x64()
    rows = []
    for T, n in ((2.0, 4), (5.0, 4), (10.0, 4), (20.0, 4), (5.0, 1), (5.0, 16)):
        r = measure(T, n)
        rows.append(r)
        mib = {k: r[f"{k}_bytes"] / 2**20 for k in ("run", "jacfwd", "jacrev")}
        print(
            f"T {T:5.1f} s  N {n:3d}  run {r['run_s'] * 1e3:7.1f} ms, {mib['run']:6.2f} MiB/pt"
            f" | jacfwd x{r['jacfwd_over_run']:5.2f}, {mib['jacfwd']:6.2f} MiB/pt"
            f" | jacrev x{r['jacrev_over_run']:5.2f}, {mib['jacrev']:6.2f} MiB/pt",
            flush=True,
        )
    out = ROOT / "benchmarks" / "results" / "gradient_cost.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
