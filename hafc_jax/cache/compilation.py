"""JAX's persistent compilation cache in the user cache folder."""

from __future__ import annotations

from pathlib import Path

from ._paths import cache_dir, cache_enabled


def enable_compilation_cache(min_compile_time_s: float = 0.1) -> Path | None:
    """Turn on JAX's persistent compilation cache in ``cache_dir() / "jax"``.

    Compiled executables that took at least ``min_compile_time_s`` to compile are written there
    and read back by later processes (same JAX version, backend and program), so a second run
    skips XLA compilation. Returns the folder, or None (and changes nothing) where
    ``HAFC_JAX_CACHE=0``. Call it before the first compilation (entry points: the CLI, scripts).
    """
    if not cache_enabled():
        return None
    import jax

    path = cache_dir() / "jax"
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
    return path
