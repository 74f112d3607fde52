"""A run parameter's declaration and the rules a value may have to satisfy (no JAX, no NumPy).

``hafc_jax.parameters`` lists the engine's run parameters with these; an adaptive law beyond the
paper declares its own learning parameters with them too (``hafc_jax/laws/``), which is why they
live apart from that list (the list imports the laws' declarations).
"""

from __future__ import annotations

from dataclasses import dataclass

# rules: what a value must satisfy wherever it enters (config, --set, grid, Python API)
NONNEGATIVE = "nonnegative"  # finite and >= 0
POSITIVE = "positive"  # finite and > 0
FINITE = "finite"
INTEGER = "integer"  # any integer (a seed)
DAMAGE = "damage_case"  # an integer in DAMAGE_CASES
ALTITUDE = "altitude"  # 0 <= h < tropopause


@dataclass(frozen=True)
class Field:
    """One run parameter."""

    name: str
    group: str  # the sub-tree of closed_loop.Params it feeds
    rule: str
    unit: str
    symbol: str  # the paper's symbol, for plots and tables
    label: str  # a few words for a reader
    integer: bool = False
    default: float = 0.0  # the config default (used for the laws' own fields)
