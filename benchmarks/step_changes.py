"""What each change of the closed-loop step bought: the GTM loop compiled with and without it,
side by side in one process (docs/benchmarks.md, "What each change bought").

The earlier implementations are not kept in the package: this script loads them from git
(``git show REV:path``, default REV = d1ede20, the code before the step work) into throw-away
modules and patches them in while a variant is traced. Variants:

- ``now``: the package as it is;
- ``lapack-solves``: the 3 x 3 solves (inertia, guarded inversion) by ``jnp.linalg.solve`` (LAPACK
  getrf + trsm custom calls, one small factorisation per batch member) instead of
  ``hafc_jax.linalg3.solve3``;
- ``gather-lookups``: the aero build-up and table lookups of REV (a gather of the 2^d cell
  corners one by one per lookup, one breakpoint search per lookup and dimension);
- ``before``: both.

Each variant is compiled once per batch size, then the variants' runs alternate (repeats
interleaved, so load drifts hit all alike); the time is CPU process time (the machine is shared:
wall time is not this process's). Agreement: every variant's pitch ISE equals ``now``'s to
1e-12 (the horizon must reach past the doublet's start at 1 s; before it the ISE is rounding
noise).

    python benchmarks/step_changes.py             # B = 1, 64, 256; 2 s; direct law
    python benchmarks/step_changes.py --quick     # B = 16; 1.5 s; now and before only
    python benchmarks/step_changes.py --hybrid    # the hybrid RLS law
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CONFIG = ROOT / "configs" / "gtm_damaged_wing.toml"


def _old_aero(rev: str):
    """The aero module of ``rev`` with its interp, imported from a temporary folder."""
    tmp = Path(tempfile.mkdtemp(prefix="hafc_old_"))
    for name in ("interp", "aero"):
        src = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:hafc_jax/aircraft/{name}.py"],
            check=True, capture_output=True, text=True,
        ).stdout  # fmt: skip
        src = src.replace("from .interp import", "from old_interp import")
        src = src.replace("from .mass import", "from hafc_jax.aircraft.mass import")
        src = src.replace("from .tables import", "from hafc_jax.aircraft.tables import")
        (tmp / f"old_{name}.py").write_text(src)
    sys.path.insert(0, str(tmp))
    spec = importlib.util.spec_from_file_location("old_aero", tmp / "old_aero.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def variants(rev: str):
    import jax.numpy as jnp

    import hafc_jax.aircraft.dynamics as dynamics
    import hafc_jax.aircraft.rigid_body as rigid_body
    import hafc_jax.control._inversion as inversion

    old_aero = _old_aero(rev)

    @contextlib.contextmanager
    def patched(solves: bool, lookups: bool):
        saved = rigid_body.solve3, inversion.solve3, dynamics.aero_force_moment
        if solves:
            rigid_body.solve3 = inversion.solve3 = jnp.linalg.solve
        if lookups:
            dynamics.aero_force_moment = old_aero.aero_force_moment
        try:
            yield
        finally:
            rigid_body.solve3, inversion.solve3, dynamics.aero_force_moment = saved

    return {
        "now": functools.partial(patched, False, False),
        "lapack-solves": functools.partial(patched, True, False),
        "gather-lookups": functools.partial(patched, False, True),
        "before": functools.partial(patched, True, True),
    }


def batch_params(config, n: int):
    import jax.numpy as jnp
    import numpy as np

    from hafc_jax.closed_loop import default_params
    from hafc_jax.closed_loop._params import RunParams

    base = default_params(config)
    leaves = {k: jnp.full((n,), v, dtype=v.dtype) for k, v in base._asdict().items()}
    leaves["gamma"] = jnp.asarray(np.logspace(0.0, np.log10(3e3), n))
    leaves["mu"] = jnp.asarray(np.where(np.arange(n) % 2 == 0, 0.0, 0.1))
    return RunParams(**leaves)


def measure(config, batch: int, chosen: dict, repeats: int) -> list[dict]:
    import jax
    import numpy as np

    from hafc_jax.closed_loop import _simulate as sim
    from hafc_jax.closed_loop import inputs

    s = sim.structure(config)
    params = jax.device_put(batch_params(config, batch))
    args = inputs(config, params)
    call = (args[0], args[1], params, args[2])
    built = {}
    for name, patch in chosen.items():
        with patch():
            fn = jax.jit(
                jax.vmap(functools.partial(sim._run_condition, s, sim.plant_of(s)),
                         in_axes=(None, None, 0, 0))
            )  # fmt: skip
            t0 = time.process_time()
            built[name] = fn.lower(*call).compile()
            built[name + ".compile"] = time.process_time() - t0
    times = {name: [] for name in chosen}
    outs = {}
    for _ in range(repeats):
        for name in chosen:
            t0 = time.process_time()
            outs[name] = jax.block_until_ready(built[name](*call))
            times[name].append(time.process_time() - t0)
    ref = np.asarray(outs["now"].metrics.ise)[:, 1]  # pitch (the doublet starts at 1 s)
    rows = []
    for name in chosen:
        t = statistics.median(times[name])
        ise = np.asarray(outs[name].metrics.ise)[:, 1]
        rows.append({
            "variant": name, "batch": batch, "steps": config.n_steps,
            "compile_cpu_s": built[name + ".compile"], "run_cpu_s": t, "times": times[name],
            "us_per_run_step": 1e6 * t / (batch * config.n_steps),
            "ise_max_rel_diff": float(np.max(np.abs(ise - ref) / np.maximum(np.abs(ref), 1e-300))),
        })  # fmt: skip
    now = rows[0]["run_cpu_s"]
    for r in rows:
        r["now_speedup"] = r["run_cpu_s"] / now
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="B = 16, 1.5 s, now and before only")
    ap.add_argument("--hybrid", action="store_true", help="the hybrid RLS law (default direct)")
    ap.add_argument("--batches", default="1,64,256")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rev", default="d1ede20", help="git revision of the earlier lookups")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)

    import hafc_jax
    from hafc_jax.closed_loop import load_config

    hafc_jax.enable_x64()
    law = {"indirect": "rls", "r": 100.0} if a.hybrid else {}
    batches = [16] if a.quick else [int(b) for b in a.batches.split(",")]
    duration, repeats = (1.5, 2) if a.quick else (a.duration, a.repeats)
    config = load_config(CONFIG, overrides={"duration_s": duration, **law})
    every = variants(a.rev)
    chosen = {k: every[k] for k in (("now", "before") if a.quick else every)}
    load0 = os.getloadavg()
    rows = []
    for b in batches:
        for r in measure(config, b, chosen, repeats):
            rows.append(r)
            print(
                f"B={b:5d} {r['variant']:15s} {r['us_per_run_step']:8.2f} us/run-step (CPU)"
                f"  x{r['now_speedup']:.2f} the time of now  compile {r['compile_cpu_s']:5.1f} s"
                f"  ISE vs now {r['ise_max_rel_diff']:.1e}",
                flush=True,
            )
            if r["ise_max_rel_diff"] > 1e-12:
                print(f"  variant {r['variant']} disagrees with now", file=sys.stderr)
                return 1
    result = {"law": "hybrid_rls" if a.hybrid else "direct", "rev": a.rev, "rows": rows,
              "load_before": load0, "load_after": os.getloadavg(),
              "machine": platform.platform(), "python": platform.python_version()}  # fmt: skip
    if not a.quick:
        out = a.out or HERE / "results" / f"step_changes_{result['law']}_{platform.node()}.json"
        Path(out).write_text(json.dumps(result, indent=1))
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
