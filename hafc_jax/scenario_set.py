"""A sweep's scenario set: the ``[scenarios]`` table of a spec (issue 19).

Every design point of the grid runs every scenario: the scenarios are one more grid dimension,
``scenario``, the last (a design's scenarios are neighbours in the file and in the batches),
along which each scenario parameter is a coordinate (a zip group)::

    [scenarios]                          # a grid: the cartesian product of the lists
    damage_case = [0, 1, 3, 4, 5, 6]
    eas_kt = [80.0, 100.0, 130.0]
    weights = [...]                      # optional: one per scenario (default: equal)
    quantile = 0.9                       # optional: the level of the robust quantile

    [scenarios]                          # or an explicit list
    list = [{damage_case = 4, eas_kt = 100.0}, {damage_case = 0, eas_kt = 80.0}]

Any run parameter may be a scenario parameter (damage_case, eas_kt, altitude_ft, delay_s,
actuator_tau_s, doublet_amplitude, gyro_noise_std, seed, ...), but not one the [grid] also
sweeps. The reductions over the scenarios (worst, weighted mean, quantile, binding scenario,
every scenario ok) are ``hafc_jax.sweep.robust``.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

from pydantic import BaseModel, ConfigDict

from . import parameters as names

SCENARIO_DIM = "scenario"
MAX_SCENARIOS = 100_000  # a scenario set is what every design point runs: checked before it is made
_KEYS = ("list", "weights", "quantile")


class ScenarioSet(BaseModel):
    """The scenarios of a sweep: ``values[i][s]`` is parameter ``axes[i]`` in scenario s."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    axes: tuple[str, ...]
    values: tuple[tuple[float, ...], ...]
    weights: tuple[float, ...]
    quantile: float = 0.9

    @property
    def size(self) -> int:
        return len(self.weights)

    def label(self, s: int) -> str:
        """Scenario s in words: ``damage_case=4, eas_kt=100``."""
        return ", ".join(f"{a}={v[s]:g}" for a, v in zip(self.axes, self.values, strict=True))


class ScenarioError(ValueError):
    """A ``[scenarios]`` table that cannot be used (one line)."""


def _value(name: str, v: Any, where: str) -> float:
    if name not in names.FIELDS and name not in names.AXIS_GROUPS:
        raise ScenarioError(f"{where}: '{name}' is not a run parameter")
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(f"{where}.{name}: expected a number, got {v!r}")
    field = names.field_of(name)
    err = names.rule_error(
        names.AXIS_GROUPS.get(name, (name,))[0], int(v) if field.integer else float(v)
    )
    if err or (field.integer and float(v) != int(v)):
        raise ScenarioError(f"{where}.{name}: {err or f'must be an integer, got {v!r}'}")
    return float(v)


def parse_scenarios(raw: Any, grid_axes: tuple[str, ...], where: str = "scenarios") -> ScenarioSet:
    """The ``[scenarios]`` table (module docstring) as a ScenarioSet; ``grid_axes`` are the
    [grid]'s axis names (a scenario parameter may not be one)."""
    if not isinstance(raw, dict) or not raw:
        raise ScenarioError(f"{where} must be a table of run parameters (or list = [...])")
    params = {k: v for k, v in raw.items() if k not in _KEYS}
    if "list" in raw:
        if params:
            raise ScenarioError(f"{where}: give either list = [...] or parameter lists, not both")
        rows = raw["list"]
        if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
            raise ScenarioError(f"{where}.list must be a non-empty list of tables")
        axes = tuple(dict.fromkeys(k for r in rows for k in r))
        missing = [(i, a) for i, r in enumerate(rows) for a in axes if a not in r]
        if missing:
            i, a = missing[0]
            raise ScenarioError(
                f"{where}.list[{i}] does not set '{a}' (every scenario sets the same keys)"
            )
        table = [
            tuple(_value(a, r[a], f"{where}.list[{i}]") for a in axes) for i, r in enumerate(rows)
        ]
    else:
        axes = tuple(params)
        lists = []
        for a, v in params.items():
            vs = v if isinstance(v, list) else [v]
            if not vs:
                raise ScenarioError(f"{where}.{a} is empty")
            lists.append([_value(a, x, where) for x in vs])
        n = math.prod(len(v) for v in lists)
        if n > MAX_SCENARIOS:  # refused before the product is made
            raise ScenarioError(
                f"{where}: {n:,} scenarios, more than {MAX_SCENARIOS:,}; sweep the rest as "
                "[grid] axes"
            )
        table = list(itertools.product(*lists))
    clash = [a for a in axes if a in grid_axes or names.GROUP_OF.get(a) in grid_axes
             or any(m in grid_axes for m in names.AXIS_GROUPS.get(a, ()))]  # fmt: skip
    if clash:
        raise ScenarioError(f"{where}.{clash[0]} is also a [grid] axis: sweep it in one of them")
    if len(set(table)) != len(table):
        dup = next(t for t in table if table.count(t) > 1)
        raise ScenarioError(
            f"{where}: the scenario {dict(zip(axes, dup, strict=True))} appears twice"
        )
    n = len(table)
    weights = raw.get("weights", [1.0] * n)
    if not isinstance(weights, list) or len(weights) != n:
        raise ScenarioError(f"{where}.weights must be a list of {n} numbers (one per scenario)")
    for w in weights:
        if (
            isinstance(w, bool)
            or not isinstance(w, int | float)
            or not (math.isfinite(w) and w >= 0)
        ):
            raise ScenarioError(f"{where}.weights must be finite and >= 0, got {w!r}")
    if not sum(weights) > 0:
        raise ScenarioError(f"{where}.weights must not all be 0")
    q = raw.get("quantile", 0.9)
    if isinstance(q, bool) or not isinstance(q, int | float) or not 0.0 <= q <= 1.0:
        raise ScenarioError(f"{where}.quantile must be a number in [0, 1], got {q!r}")
    return ScenarioSet(
        axes=axes,
        values=tuple(tuple(t[i] for t in table) for i in range(len(axes))),
        weights=tuple(float(w) for w in weights),
        quantile=float(q),
    )


def larger_is_better(name: str) -> bool:
    """Margins (and closed-loop-stable flags) are better larger; everything else smaller: the
    direction of every reduction over scenarios (worst, binding, holds)."""
    return "margin" in name or "stable" in name
