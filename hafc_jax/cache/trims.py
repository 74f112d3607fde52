"""Trims and linearisations of the GTM T2 cached on disk (no cold start for ``trim``).

``cached_trim_and_linearize(eas_kt, altitude_ft, damage_case)`` returns what
``trim(load_gtm(), ...)`` and ``linearize(gtm, trim)`` compute, as NumPy arrays, in float64
whatever JAX's default precision. A hit is bit-identical to the computation (the arrays are
stored raw in a ``.npz``). The key is a SHA-256 of

- the model data: the bytes of the vendored ``aero_tables.npz`` and ``airframe.json``;
- the condition: EAS, altitude (exact float bits), damage case, ``wings_level``;
- the code version: the source of every module of ``hafc_jax/aircraft/``, this file's
  ``FORMAT_VERSION``, the package version and the jax/jaxlib versions;

so any change of the tables, the aircraft code or JAX misses and recomputes. A file that cannot be
read, or whose stored key or fields do not match, is ignored and rewritten; a folder that cannot be
written only costs the cache (the result is returned all the same). Files are written atomically
(a temporary file renamed into place), so concurrent processes never read half a file.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._paths import cache_dir, cache_enabled

if TYPE_CHECKING:
    from ..aircraft import LinearModel, Trim

FORMAT_VERSION = 1
_PACKAGE_DIR = Path(__file__).resolve().parent.parent
_AIRCRAFT_DIR = _PACKAGE_DIR / "aircraft"
_DATA_DIR = _PACKAGE_DIR / "data" / "gtm_t2"  # what hafc_jax.aircraft.tables.load_gtm reads
_DATA_FILES = ("aero_tables.npz", "airframe.json")
_KEY_FIELD = "__key__"


def _sha256_files(paths) -> str:
    h = hashlib.sha256()
    for path in paths:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@functools.cache
def model_data_hash() -> str:
    """SHA-256 of the vendored model data the aircraft loads (tables and airframe)."""
    return _sha256_files(_DATA_DIR / name for name in _DATA_FILES)


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"


@functools.cache
def code_version() -> str:
    """SHA-256 of what the cached numbers depend on in code: the aircraft modules' source, the
    cache format, the package version and the jax/jaxlib versions."""
    from .. import __version__

    h = hashlib.sha256()
    h.update(f"format={FORMAT_VERSION};hafc_jax={__version__};".encode())
    h.update(f"jax={_version('jax')};jaxlib={_version('jaxlib')};".encode())
    h.update(_sha256_files(sorted(_AIRCRAFT_DIR.glob("*.py"))).encode())
    return h.hexdigest()


def _condition(eas_kt, altitude_ft, damage_case, wings_level) -> dict[str, Any]:
    case = int(damage_case)
    if case != damage_case:
        raise ValueError(f"damage_case must be an integer, got {damage_case!r}")
    return {
        "eas_kt": float(eas_kt).hex(),
        "altitude_ft": float(altitude_ft).hex(),
        "damage_case": case,
        "wings_level": bool(wings_level),
    }


def trim_cache_key(
    eas_kt: float, altitude_ft: float, damage_case: int, wings_level: bool = False
) -> str:
    """The cache key (hex SHA-256) of a condition with the current model data and code."""
    payload = {
        "data": model_data_hash(),
        "code": code_version(),
        "condition": _condition(eas_kt, altitude_ft, damage_case, wings_level),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def trim_cache_path(
    eas_kt: float, altitude_ft: float, damage_case: int, wings_level: bool = False
) -> Path:
    """Where the condition's trim and linear model are (or would be) stored."""
    key = trim_cache_key(eas_kt, altitude_ft, damage_case, wings_level)
    return cache_dir() / "trims" / f"trim-{key[:40]}.npz"


# ---- (un)flattening the NamedTuples to named arrays -------------------------------------------


def _flatten(prefix: str, tree, out: dict[str, np.ndarray]) -> None:
    if hasattr(tree, "_fields"):
        for name, value in zip(tree._fields, tree, strict=True):
            _flatten(f"{prefix}.{name}", value, out)
    else:
        out[prefix] = np.asarray(tree)


def _unflatten(prefix: str, cls, arrays) -> Any:
    """Rebuild NamedTuple ``cls`` from ``arrays[prefix.field...]`` (KeyError if one is missing)."""
    from ..aircraft import Controls, GTMState

    nested = {"state": GTMState, "controls": Controls}
    values = []
    for name in cls._fields:
        key = f"{prefix}.{name}"
        if name in nested and prefix == "trim":
            values.append(_unflatten(key, nested[name], arrays))
        else:
            values.append(np.array(arrays[key]))  # a copy: independent of the file
    return cls(*values)


def _compute(eas_kt, altitude_ft, damage_case, wings_level) -> tuple[Trim, LinearModel]:
    import jax

    from ..aircraft import linearize, load_gtm, trim

    with jax.enable_x64(True):
        gtm = load_gtm()
        if any(leaf.dtype != np.float64 for leaf in jax.tree.leaves(gtm)):
            gtm = load_gtm.__wrapped__()  # first loaded in float32: a float64 copy
        tr = trim(gtm, float(eas_kt), float(altitude_ft), int(damage_case), wings_level=wings_level)
        lin = linearize(gtm, tr)
        return jax.tree.map(np.array, (tr, lin))


def _load(path: Path, key: str) -> tuple[Trim, LinearModel] | None:
    from ..aircraft import LinearModel, Trim

    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z[_KEY_FIELD]) != key:
                return None
            arrays = {name: z[name] for name in z.files}
        return _unflatten("trim", Trim, arrays), _unflatten("lin", LinearModel, arrays)
    except Exception:  # noqa: BLE001 - any unreadable file is a miss, never a crash
        return None


def _store(path: Path, key: str, result: tuple[Trim, LinearModel]) -> None:
    arrays: dict[str, np.ndarray] = {_KEY_FIELD: np.asarray(key)}
    _flatten("trim", result[0], arrays)
    _flatten("lin", result[1], arrays)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.stem, suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass  # an unwritable cache only costs the cache
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def cached_trim_and_linearize(
    eas_kt: float, altitude_ft: float, damage_case: int = 0, wings_level: bool = False
) -> tuple[Trim, LinearModel]:
    """``trim`` and ``linearize`` of the GTM T2 at a condition, from the disk cache if there.

    Returns ``(Trim, LinearModel)`` with NumPy leaves, exactly what the computation gives (a hit
    is bit-identical; check ``Trim.converged`` as for ``trim``: a failed trim is cached too, it is
    what the computation returns). ``HAFC_JAX_CACHE=0``: computed, nothing read or written.
    """
    if not cache_enabled():
        return _compute(eas_kt, altitude_ft, damage_case, wings_level)
    key = trim_cache_key(eas_kt, altitude_ft, damage_case, wings_level)
    path = cache_dir() / "trims" / f"trim-{key[:40]}.npz"
    hit = _load(path, key) if path.exists() else None
    if hit is not None:
        return hit
    result = _compute(eas_kt, altitude_ft, damage_case, wings_level)
    _store(path, key, result)
    return result
