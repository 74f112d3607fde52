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
    """Where a coordinate falls on one breakpoint vector: cell ``i`` (int32) and weight ``t``
    (a node falls in the cell to its right), and the cell to its left, ``i_left``, ``t_left``
    (the same cell except at an interior node, which is the right end, t = 1, of the cell to
    its left; the symmetric derivative reads both)."""

    i: Array
    t: Array
    i_left: Array
    t_left: Array


class Table(NamedTuple):
    """A gridded table: ``grids[k]`` is the (n_k,) breakpoint vector of dimension k, ascending;
    ``data`` has shape (n_0, ..., n_{d-1}, *out_shape)."""

    grids: tuple[Array, ...]
    data: Array


def _locate(grid: Array, x: Array, clip: bool) -> Located:
    """The cells of ``x`` on ``grid``: ``grid[i] <= x < grid[i+1]`` inside the range (a node
    ``x == grid[j]`` falls in cell j, t = 0), and the cell to its left (cell j - 1, t = 1, at an
    interior node; else the same)."""
    n = grid.shape[0]
    if clip:
        x = jnp.clip(x, grid[0], grid[-1])
    i = jnp.searchsorted(grid, x, side="right", method="compare_all") - 1
    i = jnp.clip(i, 0, n - 2).astype(jnp.int32)
    lo = grid[i]
    t = (x - lo) / (grid[i + 1] - lo)
    i_left = jnp.where((t == 0) & (i > 0), i - 1, i)
    lo_left = grid[i_left]
    t_left = (x - lo_left) / (grid[i_left + 1] - lo_left)
    return Located(i, t, i_left, t_left)


def locate(grid: Array, x: Array, clip: bool = False) -> Located:
    """The cell of ``x`` on ``grid`` as ``interp`` finds it (a node falls in the cell to its
    right), to be shared by the lookups of several tables on the same breakpoints
    (``interp(..., located=...)``): one search instead of one per table."""
    return _locate(grid, jnp.asarray(x), clip)


def _corners(data, index, cells, weights):
    """The interpolant in the given cells with the given weights: the cell's 2^d corners as one
    contiguous block (a dynamic slice, not 2^d gathers), then one linear interpolation per
    dimension, ``block[0] + t (block[1] - block[0])`` written as ``(1 - t) block[0] + t
    block[1]``, exact at the nodes (t = 0 or 1)."""
    d, m = len(cells), len(index)
    start = [jnp.asarray(i, jnp.int32) for i in index] + list(cells)
    start += [jnp.int32(0)] * (data.ndim - d - m)
    size = (1,) * m + (2,) * d + data.shape[m + d :]
    block = jax.lax.dynamic_slice(data, start, size).reshape(size[m:])
    for t in weights:
        block = (1.0 - t) * block[0] + t * block[1]
    return block


def _located(grids, point, clip, located):
    """Per dimension the cells of ``point[k]``: the shared ``located[k]`` where given, else one
    search."""
    given = located if located is not None else (None,) * len(grids)
    return [
        given[k] if given[k] is not None else _locate(grids[k], point[k], clip[k])
        for k in range(len(grids))
    ]


@partial(jax.custom_jvp, nondiff_argnums=(5,))
def _interp(grids, data, point, index, located, clip):
    cells = _located(grids, point, clip, located)
    return _corners(data, index, [c.i for c in cells], [c.t for c in cells])


@_interp.defjvp
def _interp_jvp(clip, primals, tangents):
    # The symmetric derivative: the mean of the JVPs in the right and the left cell of every
    # dimension, both from the one search of the value (the shared ``located``, whose weights'
    # tangents come with it, or a search here) -- per table only the slices and the lerps.
    grids, data, point, index, located = primals
    _, ddata, dpoint, _, dlocated = tangents
    cells, dcells = [], []
    for k in range(len(grids)):
        if located is not None and located[k] is not None:
            cells.append(located[k])
            dcells.append(dlocated[k])
        else:
            c, dc = jax.jvp(partial(_locate, grids[k], clip=clip[k]), (point[k],), (dpoint[k],))
            cells.append(c)
            dcells.append(dc)

    def corners(ii, ts, dts):
        return jax.jvp(lambda dat, *w: _corners(dat, index, ii, w), (data, *ts), (ddata, *dts))

    y, dy_right = corners([c.i for c in cells], [c.t for c in cells], [c.t for c in dcells])
    _, dy_left = corners(
        [c.i_left for c in cells], [c.t_left for c in cells], [c.t_left for c in dcells]
    )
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
    other tables on the same breakpoints, or None; it sets the value and, through its weights'
    tangents, the derivative (``point[k]``'s tangent is not read again), so it must be the
    locate of ``point[k]``. Returns an array of shape ``data.shape[m + d:]``.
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
