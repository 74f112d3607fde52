"""The stored programs a command will call, prepared from its last run's manifest
(hafc_jax/cache/prefetch.py): a prepared program's first call compiles and reads nothing, gives
the plain jit's bytes, and a stale or missing manifest changes nothing but the time."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from hafc_jax.cache import prefetch

CHILD = r"""
import json, sys
import jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
from hafc_jax.cache import enable_compilation_cache, prefetch, programs
enable_compilation_cache(0.0)
mode, key = sys.argv[1], "test-key"

def fn(x, y, z):
    # the output's class is the package's: a stored file must not import it (the prefetch
    # thread reads files while the command imports; below: not imported by the prefetch)
    from hafc_jax.aircraft.atmosphere import Atmosphere

    return Atmosphere(jnp.sin(x) * y.sum() + z[0], jnp.cumsum(y), z)

prog = programs.DiskProgram(fn, "tests.prefetch", "v1")
dev = jax.devices()
# three placements: uncommitted (the default device), NumPy leaves, committed to device 1
calls = [
    (jax.device_put(np.linspace(0, 1, 5)), jax.device_put(np.arange(3.0)), np.ones(2)),
    (np.linspace(0, 2, 5), np.arange(3.0), np.ones(2)),
    tuple(jax.device_put(a, dev[1]) for a in (np.linspace(0, 3, 5), np.arange(3.0), np.ones(2))),
]
if mode.startswith("prefetch"):  # "prefetch_none": the manifest is not readable
    assert prefetch.start(key, programs.programs_dir(), programs._load) == (mode == "prefetch")
    assert prefetch.ready(120)
    assert "hafc_jax.aircraft.atmosphere" not in sys.modules
events = []
jax.monitoring.register_event_listener(lambda name, **kw: events.append(name))
jax.monitoring.register_event_duration_secs_listener(
    lambda name, secs, **kw: events.append(name))
outs = [prog(*c) for c in calls]
compiles = [e for e in events if e in ("/jax/compilation_cache/compile_requests_use_cache",
                                       "/jax/core/compile/backend_compile_duration")]
plain = [jax.jit(fn)(*c) for c in calls]
same = all(type(o) is type(p) and np.asarray(u).tobytes() == np.asarray(v).tobytes()
           for o, p in zip(outs, plain) for u, v in zip(o, p))
if mode == "record":
    prefetch.finish(key, programs.programs_dir())
print(json.dumps({"compiles": len(compiles), "same": same, "stats": programs.STATS}))
"""


def _child(tmp_path, mode: str) -> dict:
    env = {**os.environ, "HAFC_JAX_CACHE_DIR": str(tmp_path), "HAFC_JAX_CACHE": "1",
           "JAX_NUM_CPU_DEVICES": "2"}  # fmt: skip
    p = subprocess.run([sys.executable, "-c", CHILD, mode], env=env, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_a_prepared_program_compiles_and_reads_nothing_at_its_first_call(tmp_path):
    first = _child(tmp_path, "record")
    assert first["stats"]["exported"] == 1 and first["same"]
    (manifest,) = (tmp_path / "programs" / "prefetch").glob("*.json")
    listed = json.loads(manifest.read_text())["programs"]
    # one file, its three placements (uncommitted, NumPy leaves, committed to device 1)
    assert len({p["file"] for p in listed}) == 1 and len(listed) == 3
    # without the prefetch a later process reads each placement's executable at its call...
    plain = _child(tmp_path, "plain")
    assert plain["stats"]["loaded"] == 1 and plain["compiles"] >= 2 and plain["same"]
    # ... with it, the calls find them ready: nothing compiled or read, the same bytes
    warm = _child(tmp_path, "prefetch")
    assert warm["stats"] == {"exported": 0, "loaded": 1, "traced": 0}
    assert warm["compiles"] == 0 and warm["same"]


def test_a_stale_manifest_costs_nothing_but_time(tmp_path):
    _child(tmp_path, "record")
    (manifest,) = (tmp_path / "programs" / "prefetch").glob("*.json")
    data = json.loads(manifest.read_text())
    # a program that is gone and a placement on a device that is not there
    data["programs"].append({"file": "0" * 64 + ".jaxprog", "leaves": []})
    data["programs"][0]["leaves"][0][3:] = ["committed", 99]
    manifest.write_text(json.dumps(data))
    warm = _child(tmp_path, "prefetch")
    assert warm["same"] and warm["stats"]["loaded"] == 1
    manifest.write_text("not json")
    assert _child(tmp_path, "prefetch_none")["same"]


def test_the_key_holds_the_command_line_and_its_inputs_not_its_outputs(tmp_path):
    spec, out = tmp_path / "a.toml", tmp_path / "r.h5"
    spec.write_text("x = 1\n")
    out.write_bytes(b"1")

    def key(command="tune", *extra, digest="d1"):
        return prefetch.command_key(command, [str(spec), "-o", str(out), *extra], digest)

    k = key()
    out.write_bytes(b"2")
    assert key() == k
    assert key("grad") != k and key("tune", "--no-check") != k and key(digest="d2") != k
    spec.write_text("x = 2\n")
    assert key() != k


def test_a_pending_program_taken_by_its_caller_is_left_to_it(tmp_path, monkeypatch):
    from pathlib import Path

    prefetch.reset()
    entry = prefetch._Entry([])
    monkeypatch.setitem(prefetch._entries, "p.jaxprog", entry)
    assert prefetch.take(Path("p.jaxprog")) is None and entry.state == "taken"
    assert prefetch.take(Path("q.jaxprog")) is None  # not listed
    prefetch.reset()
