"""Traced programs kept on disk, so that a warm process neither traces nor lowers them.

JAX's persistent compilation cache (:mod:`.compilation`) skips XLA's compilation in a later
process, but every process still traces the closed loop to a jaxpr and lowers it to StableHLO
before it can even look the compilation up: for the GTM's batched gradient that is 8-15 s of
Python, most of a warm ``hafc tune`` call's fixed cost (issue 19 item 5, issue 21 item 3).

A :class:`DiskProgram` is a jitted function whose lowering is also kept: on the first call with
a given argument signature it exports the traced program (``jax.export``, StableHLO) to
``cache_dir() / "programs"``; a later process deserialises it and calls it (the compilation
then comes from the compilation cache). The file's name is the SHA-256 of everything the trace
depends on: the program's name and static key (a frozen ``Structure`` and the like, by ``repr``),
the argument tree and every leaf's shape and dtype, the package's own files (source and data),
the jax and jaxlib versions, the backend and the JAX settings that change a trace. A changed
line of the engine is a new key, never a stale program.

The exported program is the same StableHLO the plain jit compiles: tested bitwise equal to it
(tests/test_cache_programs.py). Calls with tracers (the program inside a user's ``jax.grad`` or
``jit``) and ``HAFC_JAX_CACHE=0`` use the plain jit; a program that cannot be exported, or a file
that cannot be read, is traced as before (and the file rewritten).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import prefetch
from ._paths import cache_dir, cache_enabled

# 2: the output tree pickled apart (bytes in the file's pickle), so that reading a file imports
# nothing of the package (the prefetch thread reads it while the command imports)
FORMAT_VERSION = 2
_PACKAGE_DIR = Path(__file__).resolve().parents[1]
# JAX settings that change what a function traces to (the rest change compilation only, which
# the compilation cache keys itself)
_TRACE_SETTINGS = (
    "jax_enable_x64",
    "jax_default_matmul_precision",
    "jax_numpy_rank_promotion",
    "jax_numpy_dtype_promotion",
    "jax_default_prng_impl",
    "jax_threefry_partitionable",
)
STATS = {"exported": 0, "loaded": 0, "traced": 0}  # this process's counts, for tests and logs


@functools.cache
def package_digest() -> str:
    """SHA-256 of every file of the installed package (its source and its vendored data)."""
    h = hashlib.sha256(f"format={FORMAT_VERSION};".encode())
    for path in sorted(_PACKAGE_DIR.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            h.update(str(path.relative_to(_PACKAGE_DIR)).encode())
            h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def programs_dir() -> Path:
    return cache_dir() / "programs"


def clear_programs() -> int:
    """Delete every stored program; returns how many files went."""
    n = 0
    for path in programs_dir().glob("*.jaxprog"):
        path.unlink(missing_ok=True)
        n += 1
    return n


def _environment() -> str:
    import jax
    import jaxlib

    settings = ";".join(f"{k}={getattr(jax.config, k, None)!r}" for k in _TRACE_SETTINGS)
    return f"jax={jax.__version__};jaxlib={jaxlib.__version__};{settings}"


def _signature(leaves) -> tuple:
    import jax.numpy as jnp
    import numpy as np

    return tuple(
        (np.shape(x), str(jnp.result_type(x)), bool(getattr(x, "weak_type", False))) for x in leaves
    )


def _platform(leaves) -> str | None:
    """``"cpu"`` where JAX's default backend is not the CPU but every JAX array among the
    arguments is on a CPU device (the analysis and the margins run on the CPU beside a GPU:
    their program must be exported for it); None (the default backend's platform) otherwise."""
    import jax

    if jax.default_backend() == "cpu":
        return None
    arrays = [x for x in leaves if isinstance(x, jax.Array)]
    if arrays and all(d.platform == "cpu" for x in arrays for d in x.devices()):
        return "cpu"
    return None


class DiskProgram:
    """``jax.jit(fn)`` whose traced program is kept on disk (see the module docstring).

    ``name`` and ``key`` name the program: two programs with equal name and key must be the
    same function (``key``'s ``repr`` enters the file name, so it must hold every number or
    choice the function's trace depends on that its arguments do not)."""

    def __init__(self, fn: Callable, name: str, key: Any):
        self.fn = fn
        import jax

        self.jitted = jax.jit(fn)
        self.name = name
        self.key = key
        self._calls: dict = {}
        self._lock = threading.Lock()

    def __call__(self, *args):
        import jax

        leaves, tree = jax.tree_util.tree_flatten(args)
        if not cache_enabled() or any(isinstance(x, jax.core.Tracer) for x in leaves):
            return self.jitted(*args)
        sig = (tree, _signature(leaves), _platform(leaves) or jax.default_backend())
        call = self._calls.get(sig)
        if call is None:
            with self._lock:  # run_chunked calls from one thread a device
                call = self._calls.get(sig)
                if call is None:
                    call = self._calls[sig] = self._program(tree, leaves, sig)
        return call(*args)

    def lower(self, *args):
        """The plain jit's lowering (the program text the stored one holds)."""
        return self.jitted.lower(*args)

    def _cache_size(self) -> int:
        """Executables compiled so far (each signature and device), as ``jax.jit``'s."""
        stored = [c for c in self._calls.values() if c is not self.jitted]
        return self.jitted._cache_size() + sum(c._cache_size() for c in stored)

    def digest(self, sig) -> str:
        text = f"{self.name};{self.key!r};{sig!r};{_environment()};{package_digest()}"
        return hashlib.sha256(text.encode()).hexdigest()

    def _program(self, tree, leaves, sig) -> Callable:
        path = programs_dir() / f"{self.digest(sig)}.jaxprog"
        call = prefetch.take(path) or _load(path)  # prefetched by the command's manifest
        if call is not None:
            STATS["loaded"] += 1
            return call
        stored = self._export(tree, leaves, _platform(leaves))
        if stored is None:  # not exportable: the plain jit, traced as ever
            STATS["traced"] += 1
            return self.jitted
        _write(path, stored)
        STATS["exported"] += 1
        return _Stored(*stored, path=path)  # this process runs the stored program too: one path

    def _export(self, tree, leaves, platform: str | None = None):
        import jax

        out_tree = []

        def flat(*xs):
            out = self.fn(*jax.tree_util.tree_unflatten(tree, xs))
            out_leaves, treedef = jax.tree_util.tree_flatten(out)
            out_tree.append(treedef)
            return out_leaves

        specs = [jax.ShapeDtypeStruct(s, d, weak_type=w) for s, d, w in _signature(leaves)]
        try:
            # for the arguments' platform: "cpu" (the analysis beside a GPU, ``_platform``),
            # else the default backend's ("cuda", not jax.default_backend()'s "gpu")
            platforms = None if platform is None else (platform,)
            exported = jax.export.export(jax.jit(flat), platforms=platforms)(*specs)
            blob = exported.serialize()
        except Exception:  # noqa: BLE001 - a program export refuses runs traced, as before
            return None
        return bytes(blob), out_tree[0]


def start_prefetch(command: str, argv: list[str]) -> str:
    """Prepare, in the background, the programs ``hafc COMMAND ARGV`` called last time
    (:mod:`.prefetch`); returns the key to pass to :func:`finish_prefetch` when it succeeds."""
    prefetch.reset()  # an in-process caller's earlier command records nothing for this one
    key = prefetch.command_key(command, argv, package_digest())
    prefetch.start(key, programs_dir(), _load)
    return key


def finish_prefetch(key: str) -> None:
    """The command succeeded: its programs are the manifest of ``key``."""
    prefetch.finish(key, programs_dir())


class DiskJit:
    """``jax.jit(fn, static_argnums=static_argnums)`` whose programs are kept on disk: one
    :class:`DiskProgram` per combination of the static arguments (hashable; their ``repr``
    joins ``name`` in the program's key, so it must name every choice they make)."""

    def __init__(self, fn: Callable, name: str, static_argnums: tuple[int, ...] = ()):
        if any(i < 0 for i in static_argnums) or len(set(static_argnums)) != len(static_argnums):
            raise ValueError(f"DiskJit: static_argnums must be distinct and >= 0, got "
                             f"{static_argnums!r}")  # fmt: skip
        self.fn = fn
        self.name = name
        self.static_argnums = tuple(sorted(static_argnums))
        self._programs: dict = {}
        functools.update_wrapper(self, fn)

    def __call__(self, *args):
        static = tuple(args[i] for i in self.static_argnums)
        dynamic = tuple(a for i, a in enumerate(args) if i not in self.static_argnums)
        program = self._programs.get(static)
        if program is None:
            program = self._programs[static] = DiskProgram(
                functools.partial(self._with_static, static), self.name, static
            )
        return program(*dynamic)

    def _with_static(self, static, *dynamic):
        it, st = iter(dynamic), iter(static)
        n = len(static) + len(dynamic)
        return self.fn(*(next(st) if i in self.static_argnums else next(it) for i in range(n)))


def disk_jit(name: str, static_argnums: tuple[int, ...] = ()):
    """Decorator: :class:`DiskJit` of the function, kept under ``name``."""
    return lambda fn: DiskJit(fn, name, static_argnums)


class _Stored:
    """A deserialised program: called like the function it was exported from. Each new
    placement of its arguments (their devices) is recorded for the command's prefetch
    manifest (:mod:`.prefetch`); :meth:`prepare` compiles it for a recorded one ahead of the
    call."""

    def __init__(self, blob: bytes, out_tree, path: Path | None = None):
        import jax

        self._call = jax.jit(jax.export.deserialize(bytearray(blob)).call)
        self._out_tree = out_tree  # a treedef, or its pickle (unpickled at the first call)
        self._path = path
        self._placements: set = set()

    def __call__(self, *args):
        import jax

        leaves = jax.tree_util.tree_leaves(args)
        if self._path is not None:
            placement = _placement(leaves)
            if placement is not None and placement not in self._placements:
                self._placements.add(placement)
                prefetch.record(self._path, placement)
        if isinstance(self._out_tree, bytes):  # its classes are the caller's: imported
            self._out_tree = pickle.loads(self._out_tree)
        return jax.tree_util.tree_unflatten(self._out_tree, self._call(*leaves))

    def prepare(self, placement) -> bool:
        """Compile for a recorded placement (``_placement``'s tuple, as the manifest holds it),
        as the call with such arguments would: JAX keeps the executable for that call. False
        where a device of it is not here."""
        import jax
        import numpy as np

        devices = {d.id: d for d in jax.devices()}
        args = []
        for shape, dtype, weak, kind, device in placement:
            shape = tuple(shape)
            if kind == "numpy":
                args.append(np.zeros(shape, dtype))
                continue
            if kind == "scalar":  # a NumPy scalar, or a Python one (its type's name)
                args.append(_PY_SCALARS[dtype] if dtype in _PY_SCALARS else np.dtype(dtype).type(0))
                continue
            sharding = None
            if kind == "committed":
                if device not in devices:
                    return False
                sharding = jax.sharding.SingleDeviceSharding(devices[device])
            args.append(jax.ShapeDtypeStruct(shape, dtype, weak_type=weak, sharding=sharding))
        self._call.lower(*args).compile()
        return True

    def _cache_size(self) -> int:
        return self._call._cache_size()


_PY_SCALARS = {"bool": False, "int": 0, "float": 0.0, "complex": 0j}


def _placement(leaves) -> tuple | None:
    """Each argument's (shape, dtype, weak type, kind, device id), kind "numpy", "scalar" (a
    NumPy scalar, dtype its dtype, or a Python one, dtype its type's name), "committed" (to its
    device) or "uncommitted" (JAX's default device); None where an argument is none of these
    (nothing is recorded for it)."""
    import jax
    import numpy as np

    out = []
    for x in leaves:
        if isinstance(x, np.ndarray):
            out.append((x.shape, x.dtype.name, False, "numpy", None))
        elif isinstance(x, np.generic):
            out.append(((), x.dtype.name, False, "scalar", None))
        elif type(x).__name__ in _PY_SCALARS and type(x) in (bool, int, float, complex):
            out.append(((), type(x).__name__, True, "scalar", None))
        elif isinstance(x, jax.Array):
            devices = x.devices()
            if len(devices) != 1:
                return None
            committed = bool(getattr(x, "_committed", True))
            out.append((x.shape, x.dtype.name, bool(x.weak_type),
                        "committed" if committed else "uncommitted",
                        next(iter(devices)).id if committed else None))  # fmt: skip
        else:
            return None
    return tuple(out)


def _load(path: Path) -> _Stored | None:
    """The stored program's caller, or None where there is none or it cannot be read (the
    file is the user's own cache, written by this module)."""
    try:
        with path.open("rb") as f:
            blob, out_tree = pickle.load(f)  # bytes, bytes: no class to import
        if not isinstance(blob, bytes) or not isinstance(out_tree, bytes):
            return None
        return _Stored(blob, out_tree, path)  # deserialises: a damaged file is refused here
    except FileNotFoundError:
        return None
    except Exception:  # noqa: BLE001 - damaged or foreign: traced again and rewritten
        return None


def _write(path: Path, stored) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            blob, out_tree = stored
            tree = pickle.dumps(out_tree, protocol=pickle.HIGHEST_PROTOCOL)
            pickle.dump((blob, tree), f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)  # atomic: a reader sees the old file, the new one or none
    except OSError:  # an unwritable cache folder costs the cache, nothing else
        pass
