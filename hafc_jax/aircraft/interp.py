"""Multilinear table interpolation, as NASA's Simulink lookup blocks do it.

``interp(table, point, clip)`` is exact at the breakpoints, linear in each cell, and per dimension
either extrapolates linearly from the end cell (``clip[k] = False``) or holds the end value
(``clip[k] = True``). The trailing dimensions of ``table.data`` beyond ``len(table.grids)`` are the
output (for the NASA tables, the coefficient vector).

Implementation: one ``searchsorted`` per (short) breakpoint vector, then one dynamic slice of the
cell's 2^d corners (a contiguous block) and one linear interpolation per dimension. No Python loop
runs over data; ``vmap`` and ``jit`` go straight through. (Against the earlier gather of the 2^d
corners one by one and a weighted sum of the corner products: 2.4-2.7x faster per lookup under
``vmap``, equal to 1e-16; docs/benchmarks.md, "What each change bought".)

Derivatives at a breakpoint. A piecewise-linear function has two one-sided slopes at a node, and
the GTM's trim sits exactly on nodes (beta = 0, p = q = r = 0). A plain JVP would pick the cell
that ``searchsorted`` picks, so a linearisation would silently depend on that side. We define the
derivative instead as the *symmetric derivative of the interpolant*: the mean of the left and right
cell slopes in every dimension (a custom JVP; it equals the ordinary slope inside a cell and is the
central finite difference of the interpolant as the step goes to zero). Tangents with respect to
the breakpoint vectors are ignored (they are constants of the model).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array


class Located(NamedTuple):
    """Where a coordinate falls on one breakpoint vector: cell ``i`` (int32) and weight ``t``."""

    i: Array
    t: Array


class Table(NamedTuple):
    """A gridded table: ``grids[k]`` is the (n_k,) breakpoint vector of dimension k, ascending;
    ``data`` has shape (n_0, ..., n_{d-1}, *out_shape)."""

    grids: tuple[Array, ...]
    data: Array


def _locate(grid: Array, x: Array, clip: bool, side: str) -> Located:
    """Cell index i (grid[i] <= x < grid[i+1] inside the range) and weight t in the cell."""
    n = grid.shape[0]
    if clip:
        x = jnp.clip(x, grid[0], grid[-1])
    # side='right': a node x == grid[j] falls in cell j (t = 0, right slope);
    # side='left': it falls in cell j-1 (t = 1, left slope). The values agree.
    i = jnp.searchsorted(grid, x, side=side, method="compare_all") - 1
    i = jnp.clip(i, 0, n - 2).astype(jnp.int32)
    lo = grid[i]
    t = (x - lo) / (grid[i + 1] - lo)
    return Located(i, t)


def locate(grid: Array, x: Array, clip: bool = False) -> Located:
    """The cell of ``x`` on ``grid`` as ``interp`` finds it (a node falls in the cell to its
    right), to be shared by the lookups of several tables on the same breakpoints
    (``interp(..., located=...)``): one search instead of one per table."""
    return _locate(grid, jnp.asarray(x), clip, "right")


def _interp_side(grids, data, point, index, clip, side, located=None):
    d, m = len(grids), len(index)
    given = located if located is not None else (None,) * d
    located = [
        given[k] if given[k] is not None else _locate(grids[k], point[k], clip[k], side)
        for k in range(d)
    ]
    # the cell's 2^d corners as one contiguous block (a dynamic slice, not 2^d gathers), then
    # one linear interpolation per dimension: block[0] + t (block[1] - block[0]) written as
    # (1 - t) block[0] + t block[1], exact at the nodes (t = 0 or 1)
    start = [jnp.asarray(i, jnp.int32) for i in index] + [loc[0] for loc in located]
    start += [jnp.int32(0)] * (data.ndim - d - m)
    size = (1,) * m + (2,) * d + data.shape[m + d :]
    block = jax.lax.dynamic_slice(data, start, size).reshape(size[m:])
    for _, t in located:
        block = (1.0 - t) * block[0] + t * block[1]
    return block


@partial(jax.custom_jvp, nondiff_argnums=(5,))
def _interp(grids, data, point, index, located, clip):
    return _interp_side(grids, data, point, index, clip, "right", located)


@_interp.defjvp
def _interp_jvp(clip, primals, tangents):
    # ``located`` (the shared cells of the value) plays no part in the derivative: both sides'
    # cells are found again from ``point``
    grids, data, point, index, _ = primals
    _, ddata, dpoint, _, _ = tangents

    def side(s):
        return lambda dat, p: _interp_side(grids, dat, p, index, clip, s)

    y, dy_right = jax.jvp(side("right"), (data, point), (ddata, dpoint))
    _, dy_left = jax.jvp(side("left"), (data, point), (ddata, dpoint))
    return y, 0.5 * (dy_right + dy_left)


def interp(
    table: Table,
    point: Array,
    clip: tuple[bool, ...] | None = None,
    index: tuple = (),
    located: tuple[Located | None, ...] | None = None,
) -> Array:
    """Multilinear interpolation of ``table`` at ``point`` (d,), in the table's units.

    clip: per dimension, True to hold the end values outside the breakpoints, False (default)
    to extrapolate linearly from the end cell. index: integer (traced) indices of leading axes
    of ``table.data`` in front of the gridded ones (e.g. the damage case of a table stacked per
    case), selected inside the same slice. located: per dimension, the ``locate`` of
    ``point[k]`` on ``table.grids[k]`` (with this lookup's clip) when the caller shares it with
    other tables on the same breakpoints, or None; it sets the value only (the derivative is
    found from ``point``), so it must be the locate of ``point[k]``. Returns an array of shape
    ``data.shape[m + d:]``.
    """
    d = len(table.grids)
    clip = (False,) * d if clip is None else tuple(bool(c) for c in clip)
    if len(clip) != d:
        raise ValueError(f"clip has {len(clip)} entries for a {d}-dimensional table")
    point = jnp.asarray(point, dtype=table.data.dtype)
    if located is not None and len(located) != d:
        raise ValueError(f"located has {len(located)} entries for a {d}-dimensional table")
    located = None if located is None else tuple(located)
    return _interp(tuple(table.grids), table.data, point, tuple(index), located, clip)
