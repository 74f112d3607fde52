"""Modules a law or a metric observer uses, imported on first use.

``hafc_jax.parameters`` reads every law's declared run parameters and every metric's units, and
the CLI imports it without starting JAX (``hafc --help``, ``hafc inspect``): so a law or a
metric file imports nothing heavy at module level. ``jnp.outer`` through ``lazy("jax.numpy")``
costs one attribute lookup at trace time, nothing in the compiled program.
"""

from __future__ import annotations

import importlib


class lazy:  # noqa: N801 - reads as a module at the use site
    """A module imported at its first attribute lookup."""

    def __init__(self, module: str):
        self._module = module

    def __getattr__(self, name: str):
        return getattr(importlib.import_module(self._module), name)


jnp = lazy("jax.numpy")
control = lazy("hafc_jax.control")
