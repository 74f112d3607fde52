"""Grid expansion: a spec's axes -> grid dimensions, shape, and per-combination values.

Combinations are numbered in C order over the grid's dimensions (the first dimension varies
slowest), so ``combination = numpy.ravel_multi_index(index, shape)``. Values are computed for
any set of combination numbers on demand; nothing per combination is held beyond what a caller
asks for (the runner asks one chunk at a time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scenario_set import SCENARIO_DIM
from .spec import SpecError, SweepSpec


@dataclass(frozen=True)
class GridDim:
    """One dimension of the grid: a single axis, or a zipped group of axes of equal length."""

    name: str
    axes: tuple[str, ...]
    size: int


@dataclass(frozen=True)
class Grid:
    dims: tuple[GridDim, ...]
    values: dict[str, np.ndarray]  # axis name -> its values along its dimension
    integer_axes: frozenset[str]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(d.size for d in self.dims)

    @property
    def size(self) -> int:
        return math.prod(self.shape)  # exact: an int64 product would wrap on a huge grid

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a for d in self.dims for a in d.axes)

    def dim_of(self, axis: str) -> int:
        for i, d in enumerate(self.dims):
            if axis in d.axes:
                return i
        raise KeyError(axis)

    def unravel(self, combos: np.ndarray) -> tuple[np.ndarray, ...]:
        """Index along each dimension of the given combination numbers."""
        return np.unravel_index(np.asarray(combos, dtype=np.int64), self.shape)

    def values_at(self, combos: np.ndarray) -> dict[str, np.ndarray]:
        """{axis: values (len(combos),)} of the given combination numbers."""
        idx = self.unravel(combos)
        return {a: self.values[a][idx[i]] for i, d in enumerate(self.dims) for a in d.axes}

    def flat(self, axis: str) -> np.ndarray:
        """The flat per-combination vector of one axis (size N)."""
        return self.values_at(np.arange(self.size))[axis]


def expand(spec: SweepSpec) -> Grid:
    """The spec's grid: dimensions in declaration order, zipped groups at their first axis."""
    group_of = {n: g for g in spec.zip for n in g}
    scenario = tuple(spec.scenarios.axes) if spec.scenarios else ()
    group_of.update({n: scenario for n in scenario})  # the last dimension, "scenario"
    dims: list[GridDim] = []
    placed: set[str] = set()
    for axis in spec.axes:
        if axis.name in placed:
            continue
        group = group_of.get(axis.name, (axis.name,))
        name = axis.name if len(group) == 1 else "zip_" + "_".join(group)
        if scenario and tuple(group) == scenario:
            name = SCENARIO_DIM
        dims.append(GridDim(name=name, axes=tuple(group), size=len(axis.values)))
        placed.update(group)
    values = {}
    for axis in spec.axes:
        dtype = np.int32 if axis.integer else np.float64
        v = np.asarray(axis.values, dtype=np.float64)
        if not np.isfinite(v).all():  # e.g. {logspace = [1, 400, 3]} overflows to inf
            raise SpecError(f"grid.{axis.name}: values are not finite ({v[~np.isfinite(v)][0]})")
        if axis.integer and (np.abs(v) > np.iinfo(np.int32).max).any():
            raise SpecError(f"grid.{axis.name}: values must fit a 32-bit integer")
        values[axis.name] = v.astype(dtype)
    integer = frozenset(a.name for a in spec.axes if a.integer)
    return Grid(dims=tuple(dims), values=values, integer_axes=integer)
