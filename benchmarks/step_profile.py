"""Where the closed-loop step's time goes: an XLA profile of the compiled GTM batch, each
executed operation attributed to the package function that emitted it.

Needs the profiler's converter (``pip install xprof``; not a dependency of the package). The
compiled run is traced once with ``jax.profiler.trace``; every leaf event (a fusion, dot, copy,
... executed by the XLA CPU runtime) is mapped through the HLO's metadata (its stack frame) to
the innermost frames of ``hafc_jax`` and summed per concern (table lookups, aero build-up, rest
of the GTM, laws, RK4 machinery, step bookkeeping, metrics). Per-event profiler overhead inflates
the total; the shares are what to read.

    python benchmarks/step_profile.py                 # direct law, B = 256, 1 s
    python benchmarks/step_profile.py --hybrid --batch 64
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import re
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONFIG = HERE.parent / "configs" / "gtm_damaged_wing.toml"

# (concern, file prefixes under hafc_jax/): an operation belongs to the concern of the innermost
# package frame that emitted it (a lookup inside the aero build-up counts as a lookup, an RK4
# update as RK4 machinery, not as the step that called it)
CONCERNS = (
    ("table lookups (locate, slice, lerp)", ("aircraft/interp",)),
    ("aero build-up outside the lookups", ("aircraft/aero",)),
    ("rest of the GTM (rigid body, engines, air data)", ("aircraft/", "linalg3")),
    ("direct law (W', W^T beta)", ("control/_direct",)),
    ("RLS law (R', Phi')", ("control/_rls",)),
    ("other control (basis, inversion, reference, PI)", ("control/",)),
    ("RK4 stage machinery (axpy, first-stage selections)", ("closed_loop/_rk4",)),
    ("metrics", ("closed_loop/_metrics", "metrics/")),
    (
        "loop wiring (delay, controller output, vector field)",
        ("closed_loop/_loop", "closed_loop/_delay", "closed_loop/_controller", "plant/"),
    ),  # noqa: E501
    ("step bookkeeping (freeze, bounds, finiteness, history)", ("closed_loop/_simulate",)),
)


def _table(hlo: str, name: str) -> list[str]:
    m = re.search(rf"^{name}\n(.*?)\n\n", hlo, re.S | re.M)
    return m.group(1).splitlines() if m else []


def _frames(hlo: str):
    files = {int(x.split()[0]): x.split()[1].strip('"') for x in _table(hlo, "FileNames")}
    locs = {
        int(x.split()[0]): dict(re.findall(r"(\w+)=(\d+)", x)) for x in _table(hlo, "FileLocations")
    }  # noqa: E501
    frames = {
        int(x.split()[0]): dict(re.findall(r"(\w+)=(\d+)", x)) for x in _table(hlo, "StackFrames")
    }  # noqa: E501

    def chain(fid: int) -> list[str]:
        out = []
        while fid in frames:
            loc = locs[int(frames[fid]["file_location_id"])]
            path = files[int(loc["file_name_id"])]
            if "hafc_jax/" in path:  # package frames only, innermost first
                out.append(path.split("hafc_jax/", 1)[-1])
            parent = int(frames[fid]["parent_frame_id"])
            if parent == fid:
                break
            fid = parent
        return out

    return chain


def concern_of(stack: list[str]) -> str:
    if stack:
        for name, prefixes in CONCERNS:
            if stack[0].startswith(prefixes):
                return name
    return "other"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hybrid", action="store_true")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--duration", type=float, default=1.0)
    a = ap.parse_args(argv)
    try:
        from xprof.convert import raw_to_tool_data
    except ImportError:
        print("step_profile.py needs the profile converter: pip install xprof", file=sys.stderr)
        return 2
    import jax
    import jax.numpy as jnp
    import numpy as np

    import hafc_jax
    from hafc_jax.closed_loop import compiled_batch, default_params, inputs, load_config
    from hafc_jax.closed_loop._params import RunParams

    hafc_jax.enable_x64()
    law = {"indirect": "rls", "r": 100.0} if a.hybrid else {}
    config = load_config(CONFIG, overrides={"duration_s": a.duration, **law})
    base = default_params(config)
    leaves = {k: jnp.full((a.batch,), v, dtype=v.dtype) for k, v in base._asdict().items()}
    leaves.update(
        dict.fromkeys(
            ("gamma_p", "gamma_q", "gamma_r"), jnp.asarray(np.logspace(0.0, np.log10(3e3), a.batch))
        )
    )
    params = RunParams(**leaves)
    args = inputs(config, params)
    fn = compiled_batch(config)  # one call on the whole batch
    exe = fn.lower(*args[:2], params, args[2]).compile()
    jax.block_until_ready(exe(*args[:2], params, args[2]))
    with tempfile.TemporaryDirectory() as tmp:
        with jax.profiler.trace(tmp):
            jax.block_until_ready(exe(*args[:2], params, args[2]))
        path = glob.glob(f"{tmp}/plugins/profile/*/*.xplane.pb")[0]
        data, _ = raw_to_tool_data.xspace_to_tool_data([path], "trace_viewer", {})
    events = [e for e in json.loads(data)["traceEvents"] if e.get("ph") == "X"]
    hlo = exe.as_text()
    chain = _frames(hlo)
    frame_of = {}
    for m in re.finditer(r"^\s+(?:ROOT )?%?([\w.\-]+) = .*?stack_frame_id=(\d+)", hlo, re.M):
        frame_of.setdefault(m.group(1), int(m.group(2)))
    shares = collections.Counter()
    kernels = 0
    for e in events:
        if e["name"] in frame_of:  # a leaf operation of the compiled program
            shares[concern_of(chain(frame_of[e["name"]]))] += e["dur"]
            kernels += 1
    total = sum(shares.values())
    law_name = "hybrid RLS" if a.hybrid else "direct"
    print(f"GTM {law_name}, B = {a.batch}, {config.n_steps} steps; load {os.getloadavg()}")
    print(f"executed kernels per step: {kernels / config.n_steps:.0f}")
    print("| concern | share of the step's executed operations |\n|---|---|")
    for name, dur in shares.most_common():
        print(f"| {name} | {100 * dur / total:.1f}% |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
