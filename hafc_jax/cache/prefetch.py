"""The stored programs a command will call, made ready in a background thread while it starts.

A warm command still pays for its compiled programs: JAX reads each executable from its
compilation cache and XLA deserialises it (the GTM's batched gradient, 1 MB: 0.8-1.0 s of a
warm ``hafc tune`` call on this project's 2-core machine; issue 19 item 5). That work does not
depend on anything the command computes, only on which programs it will call with which argument
shapes and devices, which the same command (the same arguments, the same input files, the same
engine) called last time. So:

- every :class:`~.programs.DiskProgram` call that compiles a stored program for a new argument
  placement is recorded (:func:`record`: the program file, every argument's shape, dtype, weak
  type and device);
- at the end of a successful command, :func:`finish` writes that list, in the order of first use,
  as a *manifest* ``programs/prefetch/<key>.json``; the key (:func:`command_key`) is the SHA-256
  of the command line, the bytes of its ``.toml`` and ``.json`` inputs, the environment that sets
  the devices and the package digest;
- the next run of that command calls :func:`start` before its imports and set-up: one daemon
  thread loads each listed program and compiles it for each recorded placement (``lower`` and
  ``compile`` of the stored program's own ``jax.jit``, whose compilation JAX then reuses for the
  real call: tested, tests/test_cache_prefetch.py). XLA's deserialisation runs outside the GIL,
  so it overlaps the main thread's work on the second core.

A :class:`~.programs.DiskProgram` asks :func:`take` for its program file first: ready, it gets the
prefetched program; being prepared, it waits for it; not started yet, it loads the file itself
(the thread then skips it); not listed, it reads the file as ever. A stale manifest (the command's
programs changed) costs the background thread's time and nothing else: the programs are keyed
by the same digests as ever, and the manifest is rewritten at the command's end. Nothing here
changes a result: the prefetched program is the same stored program, compiled by the same JAX
call for the same argument types.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

from ._paths import cache_enabled

MANIFEST_VERSION = 1
# environment variables that decide the devices and so the placements and executables
_DEVICE_ENV = ("JAX_PLATFORMS", "JAX_NUM_CPU_DEVICES", "HAFC_JAX_DEVICES", "XLA_FLAGS",
               "CUDA_VISIBLE_DEVICES", "JAX_ENABLE_X64", "HAFC_JAX_FLOAT32")  # fmt: skip
_INPUT_SUFFIXES = (".toml", ".json")
_INPUT_MAX_BYTES = 4 << 20

_lock = threading.Lock()
_recorded: list[dict] = []  # this process's placements, first use first
_seen: set = set()
_entries: dict[str, _Entry] = {}  # program file name -> its prefetch, for this process
_stop = threading.Event()


class _Entry:
    """One program file of the manifest: pending, taken by the main thread, or prepared."""

    def __init__(self, placements: list):
        self.placements = placements
        self.state = "pending"  # -> "running" (the thread) or "taken" (a caller) -> "done"
        self.done = threading.Event()
        self.program = None


def command_key(command: str, argv: list[str], digest: str) -> str:
    """The manifest's key for ``hafc COMMAND ARGV``: the command line, the bytes of every
    argument that names a ``.toml`` or ``.json`` file (the spec, the config and the like; an
    output file is not hashed, so a rewritten result does not change the key), the device
    environment and ``digest``, the package's (a changed engine starts a new manifest)."""
    h = hashlib.sha256(f"v{MANIFEST_VERSION};{command};{digest};".encode())
    for name in _DEVICE_ENV:
        h.update(f"{name}={os.environ.get(name)!r};".encode())
    for arg in argv:
        h.update(f"arg={arg!r};".encode())
        path = Path(arg)
        if path.suffix in _INPUT_SUFFIXES and path.is_file():
            try:
                if path.stat().st_size <= _INPUT_MAX_BYTES:
                    h.update(hashlib.sha256(path.read_bytes()).digest())
            except OSError:
                pass
    return h.hexdigest()


def manifest_path(folder: Path, key: str) -> Path:
    """The manifest of ``key`` among the programs of ``folder``."""
    return folder / "prefetch" / f"{key}.json"


def record(path: Path, placement: tuple) -> None:
    """A stored program compiled for a new placement (``programs._Stored``): kept for the
    manifest, once per (file, placement)."""
    k = (path.name, placement)
    with _lock:
        if k not in _seen:
            _seen.add(k)
            _recorded.append({"file": path.name, "leaves": [list(x) for x in placement]})


def start(key: str, folder: Path, load: Callable) -> bool:
    """Prepare the programs of ``folder`` the manifest ``key`` lists, in a daemon thread
    (``load(path)``: the stored program, with its ``prepare(placement)``); False where there
    is no manifest (or the cache is off). Call it once, before the command's work."""
    if not cache_enabled():
        return False
    try:
        data = json.loads(manifest_path(folder, key).read_text())
        if data.get("version") != MANIFEST_VERSION:
            return False
        by_file: dict[str, list] = {}
        for item in data["programs"]:
            by_file.setdefault(str(item["file"]), []).append(item["leaves"])
    except (OSError, ValueError, KeyError, TypeError):  # none yet, or not ours: no prefetch
        return False
    with _lock:
        _stop.clear()
        _entries.clear()
        _entries.update({f: _Entry(p) for f, p in by_file.items()})
    # here, not in the thread: the two threads never import one module at once (the
    # stored files import nothing else: programs.FORMAT_VERSION 2)
    import jax  # noqa: F401
    import jax.export  # noqa: F401

    threading.Thread(target=_prepare_all, args=(folder, load), name="hafc-prefetch",
                     daemon=True).start()  # fmt: skip
    return True


def take(path: Path):
    """The prefetched program of ``path`` (a ``programs._Stored``), waiting while the thread
    prepares it; None where it is not listed or not started (the caller loads it itself)."""
    with _lock:
        entry = _entries.get(path.name)
        if entry is None:
            return None
        if entry.state == "pending":
            entry.state = "taken"  # the caller loads it; the thread skips it
            return None
    entry.done.wait()
    return entry.program


def ready(timeout: float | None = None) -> bool:
    """Wait until every listed program is prepared or taken (tests and benchmarks; a command
    never waits for programs it does not call); False on the timeout."""
    with _lock:
        entries = list(_entries.values())
    return all(e.done.wait(timeout) or e.state == "taken" for e in entries)


def finish(key: str, folder: Path) -> None:
    """Stop preparing (the thread ends after its current program) and write this process's
    manifest under ``key`` in ``folder``, atomically; an unwritable cache folder costs the
    manifest only."""
    _stop.set()
    if not cache_enabled():
        return
    with _lock:
        programs = list(_recorded)
    if not programs:
        return
    path = manifest_path(folder, key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump({"version": MANIFEST_VERSION, "programs": programs}, f)
        os.replace(tmp, path)
    except OSError:
        pass


def reset() -> None:
    """Forget this process's records and prefetches (tests; an in-process caller's next
    command)."""
    _stop.set()
    with _lock:
        _recorded.clear()
        _seen.clear()
        for entry in _entries.values():
            entry.done.set()
        _entries.clear()


def _prepare_all(folder: Path, load: Callable) -> None:
    for name in list(_entries):
        if _stop.is_set():
            break
        with _lock:
            entry = _entries.get(name)
            if entry is None or entry.state != "pending":
                continue
            entry.state = "running"
        try:
            entry.program = load(folder / name)
            if entry.program is not None:
                for leaves in entry.placements:
                    entry.program.prepare(leaves)
        except Exception:  # noqa: BLE001 - a placement that fails is compiled by its call
            pass
        finally:
            entry.done.set()
