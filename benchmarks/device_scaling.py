"""What partition-independent results cost: fixed chunks dealt over devices against the previous
main's split, on 1 and 2 host devices, and the bitwise check across batch sizes and devices.

Run by hand (not a test)::

    python benchmarks/device_scaling.py            # several minutes on 2 cores
    python benchmarks/device_scaling.py --quick    # about a minute (CI smoke run)

JAX reads its device count once, when it starts, so each device count runs in its own child
process (this script with ``--child``). In each child, for the GTM (configs/gtm_damaged_wing.toml)
with the direct law and with the hybrid direct + RLS law, over a 2 s horizon (0.3 s with
``--quick``), at each batch size B:

- ``chunked``: ``simulate_batch`` as it is now (``closed_loop._devices.run_chunked``: chunks of
  8 or 64 rows, chunk i on device i mod n, one single-device program per device);
- ``previous``: the previous main's path, kept here as the baseline: the batch as lcm(n, 2)
  equal blocks, one block per device a call under ``jax.shard_map``, each block run as 64-row
  ``lax.map`` chunks (a block of at most 64 rows as one vmap);

both compiled before timing, then timed alternately call by call (the same load hits both),
the best of ``--repeats``. The ratio is ``previous / chunked`` (above 1: the new path is
faster). The rows are the first B of one fixed sequence of learning rates (some diverge), so
the parent checks that every ``chunked`` output row is the same bytes for every B and both
device counts; exit status 1 if not. The load average is recorded before and after each child.
Writes JSON to benchmarks/results/device_scaling_<host>.json (or ``--out``).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CONFIG = HERE.parent / "configs" / "gtm_damaged_wing.toml"
LAWS = {"direct": {}, "hybrid_rls": {"indirect": "rls"}}
N_MAX = 1024


def batch_params(config, n: int):
    """The first ``n`` of N_MAX runs: gamma 1 .. 1e4, the RLS R 1e3 .. 0.1 (the high gammas
    diverge, so statuses and NaN patterns are compared too)."""
    import jax.numpy as jnp

    from hafc_jax.closed_loop import default_params

    base = default_params(config)
    leaves = {k: jnp.full((n,), v, dtype=v.dtype) for k, v in base._asdict().items()}
    leaves.update(
        dict.fromkeys(
            ("gamma_p", "gamma_q", "gamma_r"), jnp.asarray(np.logspace(0.0, 4.0, N_MAX)[:n])
        )
    )
    leaves["r"] = jnp.asarray(np.logspace(3.0, -1.0, N_MAX)[:n])
    return type(base)(**leaves)


def previous_path(s, devices):
    """The previous main's ``simulate_batch`` (commit 23d8eb4): shard_map over the devices of
    the 64-row-chunked vmap, called once per group of lcm(n, 2) equal blocks."""
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from hafc_jax.closed_loop import plant_of, run_condition
    from hafc_jax.closed_loop._devices import pad_rows

    fn = functools.partial(run_condition, s, plant_of(s))
    one = jax.vmap(fn, in_axes=(None, None, 0, 0))

    def batched(a, b, c, d):
        if jax.tree_util.tree_leaves(c)[0].shape[0] <= 64:
            return one(a, b, c, d)
        return jax.lax.map(lambda cd: fn(a, b, *cd), (c, d), batch_size=64)

    if len(devices) > 1:
        mesh = Mesh(np.asarray(devices, dtype=object), ("batch",))
        rep, split = PartitionSpec(), PartitionSpec("batch")
        mapped = jax.shard_map(batched, mesh=mesh, in_specs=(rep, rep, split, split),
                               out_specs=split, check_vma=False)  # fmt: skip
        r, sp = NamedSharding(mesh, rep), NamedSharding(mesh, split)
        call = jax.jit(mapped, in_shardings=(r, r, sp, sp), out_shardings=sp)
    else:
        call = jax.jit(batched)

    def run(tables, vectors, params, cn):
        n = jax.tree_util.tree_leaves(params)[0].shape[0]
        k = math.lcm(len(devices), 2)
        block = -(-n // k)
        rows = block * len(devices)
        padded = pad_rows((params, cn), block * k)
        outs = [call(tables, vectors, *jax.tree_util.tree_map(lambda x, a=a: x[a : a + rows],
                                                               padded))
                for a in range(0, n, rows)]  # fmt: skip
        return outs

    return run


def child(job: dict) -> dict:
    import jax

    import hafc_jax
    from hafc_jax.closed_loop import batch_devices, inputs, load_config, simulate_batch, structure

    hafc_jax.enable_x64()
    devices = batch_devices()
    assert len(devices) == job["devices"], devices
    rows = []
    for law in job["laws"]:
        config = load_config(CONFIG, {"duration_s": job["duration"], **LAWS[law]})
        s = structure(config)
        old = previous_path(s, devices)
        for n in job["batches"]:
            params = batch_params(config, n)
            tables, vectors, cn = inputs(config, params)
            calls = {
                "chunked": functools.partial(simulate_batch, config, params),
                "previous": functools.partial(old, tables, vectors, params, cn),
            }
            out = {k: jax.block_until_ready(f()) for k, f in calls.items()}  # compiles
            best = dict.fromkeys(calls, math.inf)
            for _ in range(job["repeats"]):
                for k, f in calls.items():
                    t0 = time.perf_counter()
                    jax.block_until_ready(f())
                    best[k] = min(best[k], time.perf_counter() - t0)
            leaves = jax.tree_util.tree_flatten_with_path(jax.device_get(out["chunked"]))[0]
            path = Path(job["out_dir"]) / f"d{len(devices)}_{law}_{n}.npz"
            np.savez(path, **{jax.tree_util.keystr(p): np.asarray(v) for p, v in leaves})
            rows.append(dict(
                law=law, batch=n, steps=s.n_steps, chunked_s=best["chunked"],
                previous_s=best["previous"], previous_over_chunked=best["previous"]
                / best["chunked"], chunked_run_steps_per_s=n * s.n_steps / best["chunked"],
                outputs=str(path),
            ))  # fmt: skip
            r = rows[-1]
            print(f"  {len(devices)} dev {law:10s} B {n:5d}: chunked {r['chunked_s']:.3f} s, "
                  f"previous {r['previous_s']:.3f} s, previous/chunked "
                  f"{r['previous_over_chunked']:.2f}", flush=True)  # fmt: skip
    return dict(devices=len(devices), rows=rows)


def run_child(n_dev: int, job: dict) -> dict:
    env = dict(os.environ, JAX_NUM_CPU_DEVICES=str(n_dev), HAFC_JAX_DEVICES=str(n_dev))
    env.setdefault("JAX_PLATFORMS", "cpu")
    with tempfile.NamedTemporaryFile("r", suffix=".json") as fh:
        before = [round(x, 2) for x in os.getloadavg()]
        cmd = [sys.executable, __file__, "--child", json.dumps(dict(job, devices=n_dev)),
               "--child-out", fh.name]  # fmt: skip
        proc = subprocess.run(cmd, env=env, text=True, timeout=3600)
        if proc.returncode:
            raise SystemExit(f"{n_dev}-device child failed (exit {proc.returncode})")
        result = json.loads(Path(fh.name).read_text())
    result.update(load_before=before, load_after=[round(x, 2) for x in os.getloadavg()])
    return result


def same_rows(results: list[dict]) -> dict[str, bool]:
    """Per law: every chunked row the same bytes in every batch and device count."""
    verdict = {}
    for law in {r["law"] for res in results for r in res["rows"]}:
        files = [r["outputs"] for res in results for r in res["rows"] if r["law"] == law]
        data = [np.load(f) for f in files]
        ref = max(data, key=lambda d: d[".metrics.status"].shape[0])
        ok = True
        for d in data:
            n = d[".metrics.status"].shape[0]
            ok &= all(d[k].tobytes() == ref[k][:n].tobytes() for k in ref.files)
        verdict[law] = bool(ok)
    return verdict


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child-out", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        Path(a.child_out).write_text(json.dumps(child(json.loads(a.child))))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        job = dict(
            laws=["direct"] if a.quick else list(LAWS),
            batches=[1, 8, 64] if a.quick else [1, 2, 8, 256, 1024],
            duration=0.3 if a.quick else 2.0,
            repeats=2 if a.quick else a.repeats,
            out_dir=tmp,
        )
        results = [run_child(n, job) for n in (1, 2)]
        verdict = same_rows(results)
    summary = dict(host=socket.gethostname(), job=job, results=results, bitwise_equal=verdict,
                   cpu=os.cpu_count())  # fmt: skip
    out = a.out or HERE / "results" / f"device_scaling_{socket.gethostname()}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=1))
    print(f"bitwise equal over batch sizes and 1/2 devices: {verdict}; wrote {out}")
    return 0 if all(verdict.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
