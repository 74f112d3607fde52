"""Where the caches live and whether they are on (environment only; no JAX)."""

from __future__ import annotations

import os
from pathlib import Path

CACHE_DIR_ENV = "HAFC_JAX_CACHE_DIR"
CACHE_SWITCH_ENV = "HAFC_JAX_CACHE"
_OFF = ("0", "false", "no", "off")


def cache_enabled() -> bool:
    """False where ``HAFC_JAX_CACHE`` is 0 (or false/no/off); on by default."""
    return os.environ.get(CACHE_SWITCH_ENV, "1").strip().lower() not in _OFF


def cache_dir() -> Path:
    """``$HAFC_JAX_CACHE_DIR``, else ``~/.cache/hafc_jax`` (not created here)."""
    configured = os.environ.get(CACHE_DIR_ENV, "").strip()
    return Path(configured).expanduser() if configured else Path.home() / ".cache" / "hafc_jax"
