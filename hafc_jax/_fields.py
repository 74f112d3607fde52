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
    """One run parameter: its one declaration. The config key (``SimConfig``, with this
    default), the ``RunParams`` field, the leaf of ``closed_loop.Params`` (group ``group``, leaf
    ``leaf``; a per-axis group's members are one (3,) leaf named by their stem) and the row of
    docs/config.md are generated from it."""

    name: str
    group: str  # the sub-tree of closed_loop.Params it feeds ("condition": none, it is trimmed)
    rule: str
    unit: str
    symbol: str  # the paper's symbol, for plots and tables
    label: str  # a few words for a reader
    integer: bool = False
    default: float = 0.0  # the config default
    leaf: str = ""  # its name in Params.<group> ("": the field's name)


@dataclass(frozen=True)
class Vector:
    """A config key that is a vector of numbers shared by a batch (not a run parameter), and
    its leaf of ``closed_loop.Params`` (the config's ``VectorLeaves``). ``length``: 3 (per
    surface or axis), 2, or None (any: its length fixes the structure)."""

    name: str
    group: str
    unit: str
    label: str
    allowed: str  # the rule in words (docs/config.md); the config's validators apply it
    default: tuple
    length: int | None = 3
    leaf: str = ""
