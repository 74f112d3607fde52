"""A sweep's rows: the run parameters of a set of combinations, and one batch's result as the
arrays the results file takes. Shared by the local and the cluster executors (they decide the
numbers a row holds: ``cluster.NUMERIC_PARTS`` names this file)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import parameters as names
from .grid import Grid
from .spec import SpecError


def fields(tree) -> dict[str, Any]:
    """NamedTuple (or mapping) -> {field: leaf}, so new Metrics/History fields need no code."""
    if hasattr(tree, "_asdict"):
        return dict(tree._asdict())
    return dict(tree)


def batched_params(grid: Grid, base_params, combos: np.ndarray):
    """RunParams for the combinations ``combos``: swept fields from the grid, the others
    broadcast from ``base_params``; dtypes are the base's."""
    values = grid.values_at(combos)
    out = {}
    for name, leaf in fields(base_params).items():
        dtype = np.asarray(leaf).dtype
        swept = name if name in values else names.GROUP_OF.get(name)  # kp_q from axis kp
        if swept in values:
            out[name] = values[swept].astype(dtype)
        else:
            out[name] = np.full(len(combos), np.asarray(leaf), dtype=dtype)
    return type(base_params)(**out)


def check_axes(grid: Grid, base_params) -> None:
    """Every grid axis is a run parameter (or a group of them, as ``kp``)."""
    known = tuple(fields(base_params))
    for a in grid.axis_names:
        if a not in known and not set(names.AXIS_GROUPS.get(a, ("",))) <= set(known):
            raise SpecError(f"grid axis '{a}' is not a run parameter ({', '.join(known)})")


def chunk_rows(grid: Grid, base_params, chunk: np.ndarray, result, stride: int, histories: bool):
    """What ``SweepWriter.write_chunk`` takes for the combinations ``chunk`` from one padded
    batch's ``result``: (params, metrics, history, grid index, time), as NumPy arrays."""
    import jax

    result = jax.device_get(result)
    n = len(chunk)
    metrics = {k: np.asarray(v)[:n] for k, v in fields(result.metrics).items()}
    history = None
    t = None
    if histories:
        hist = {k: np.asarray(v)[:n] for k, v in fields(result.history).items()}
        hist = {k: (v[:, ::stride] if v.ndim > 1 else v) for k, v in hist.items()}
        t = hist.pop("t", None)
        t = None if t is None else t[0]
        history = hist
    params = {
        k: np.asarray(v)[:n] for k, v in fields(batched_params(grid, base_params, chunk)).items()
    }
    index = dict(zip((d.name for d in grid.dims), grid.unravel(chunk), strict=True))
    return params, metrics, history, index, t
