"""How many devices a batch is split over, decided before JAX starts (no JAX import here).

``HAFC_JAX_DEVICES=N`` caps the devices ``simulate_batch`` (and so every sweep) shards a batch
over, and sets how many host (CPU) devices the ``hafc`` entry point asks JAX for; unset, it is
one per core this process may run on. ``HAFC_JAX_DEVICES=1`` turns the sharding off. JAX's own
``JAX_NUM_CPU_DEVICES`` or ``--xla_force_host_platform_device_count`` in ``XLA_FLAGS``, when
given, are left as they are. The sharding itself is ``closed_loop._devices``.
"""

from __future__ import annotations

import os

DEVICES_ENV = "HAFC_JAX_DEVICES"


def requested_devices() -> int | None:
    """``HAFC_JAX_DEVICES`` as a positive integer (None when unset or empty); anything else is
    a ValueError with a one-line message."""
    raw = os.environ.get(DEVICES_ENV, "").strip()
    if not raw:
        return None
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{DEVICES_ENV} must be a positive integer, got {raw!r}")
    return n


def available_cores() -> int:
    """The cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def host_device_count() -> int:
    """How many host (CPU) devices to ask JAX for: ``HAFC_JAX_DEVICES``, else the cores."""
    n = requested_devices()
    return available_cores() if n is None else n


def host_devices_env(environ=None) -> dict[str, str]:
    """The environment variables that give JAX ``host_device_count()`` CPU devices when it
    starts ({} where JAX's own setting is already there)."""
    env = os.environ if environ is None else environ
    if "JAX_NUM_CPU_DEVICES" in env:
        return {}
    if "xla_force_host_platform_device_count" in env.get("XLA_FLAGS", ""):
        return {}
    return {"JAX_NUM_CPU_DEVICES": str(host_device_count())}
