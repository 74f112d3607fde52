"""hafc-jax: hybrid adaptive flight control on NASA's GTM T2, in JAX.

Importing the package changes no global state and runs no JAX. Simulations and the stability
analysis are float64: the entry points (the ``hafc`` command, the test suite) switch JAX's
``jax_enable_x64`` on; from Python call ``hafc_jax.enable_x64()`` once, before creating arrays
(``simulate`` refuses to run in float32 unless ``HAFC_JAX_X64=0`` asks for it, for a float32
throughput study).
"""

from __future__ import annotations

import os as _os

__version__ = "0.1.0"


def float32_requested() -> bool:
    """True when ``HAFC_JAX_X64=0``: the user asked for JAX's float32 default (throughput)."""
    return _os.environ.get("HAFC_JAX_X64", "1") == "0"


def float32_by_accident() -> bool:
    """True when JAX computes in float32 and ``HAFC_JAX_X64=0`` did not ask for it: what
    ``simulate`` and the analysis' entry points refuse."""
    import jax

    return not jax.config.jax_enable_x64 and not float32_requested()


def enable_x64() -> None:
    """Switch JAX to float64 (the engine's default precision), unless ``HAFC_JAX_X64=0``."""
    if not float32_requested():
        import jax

        jax.config.update("jax_enable_x64", True)


def __getattr__(name: str):
    # open_sweep / open_tune import xarray only when first used
    if name in ("open_sweep", "open_tune"):
        from hafc_jax.explore import dataset

        return getattr(dataset, name)
    raise AttributeError(f"module 'hafc_jax' has no attribute {name!r}")
