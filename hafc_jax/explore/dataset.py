"""A sweep results file as a gridded ``xarray.Dataset`` (``hafc_jax.open_sweep``).

The file stores a flat table over ``combination`` (docs/hdf5.md); here every per-combination
dataset is shown over the grid's own dimensions (C order, as the file numbers them): a single
axis is a dimension with its values as the coordinate (``gamma``), a zip group is one dimension
``zip_<a>_<b>`` with each of its axes as a coordinate along it. The trailing dimensions keep the
file's names and labels (``rate = p, q, r``, ``surface``, ``time``). The ``analysis`` group, where
``hafc analyze`` wrote one, is merged (its names prefixed ``analysis_`` where they meet a sweep
name). Each variable keeps its dataset's attributes (``units``, ``long_name``).

Rows not marked done (a sweep still running, killed or partly resumed) read as the file's own
"not run" fill: NaN (floats), -1 (signed integers: ``status = -1``), 0 (unsigned: the booleans
stored as ``uint8``, so ``done`` tells a False from a row not run); ``done`` is the mask.

Nothing is read until it is asked for: every variable is a lazy array whose reads open the
file, read the selected combinations and close it (so a dataset of a file a sweep is writing
stays valid, and a file is never held open). ``ds.load()`` reads all.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import xarray as xr
from xarray.backends import BackendArray
from xarray.core import indexing

from hafc_jax.io.analysis_store import SCALES
from hafc_jax.io.hdf5 import (
    HISTORY_PREFIX,
    PARAM_PREFIX,
    Results,
    ResultsFileError,
    as_text,
    open_for_reading,
)

ANALYSIS_GROUP = "analysis"
_SCALES = SCALES


def _attrs(ds) -> dict:
    keep = ("units", "long_name", "equation", "parameter")
    return {k: as_text(v) for k, v in ds.attrs.items() if k in keep}


def _masked_fill(dtype):
    """The file's own "not run" fill (docs/hdf5.md): NaN, -1 (signed), 0 (unsigned: booleans)."""
    return {"f": np.nan, "i": -1}.get(np.dtype(dtype).kind, 0)


class _GridArray(BackendArray):
    """One per-combination dataset seen over (grid dims..., trailing dims...), read lazily.

    A selection's grid part is turned into combination numbers (C order), read from the file in
    increasing order (one slice when they are contiguous), put back in the selection's order and
    masked where ``done`` is 0 (``masked``).
    """

    _lock = threading.Lock()  # h5py is not thread-safe; xarray may read from threads (dask)

    def __init__(self, path: Path, name: str, grid_shape, trailing, dtype, masked: bool):
        self.path, self.name, self.grid_shape = path, name, tuple(grid_shape)
        self.shape = self.grid_shape + tuple(trailing)
        self.dtype = np.dtype(dtype)
        self.masked = masked

    def __getitem__(self, key):
        return indexing.explicit_indexing_adapter(
            key, self.shape, indexing.IndexingSupport.BASIC, self._raw
        )

    def _raw(self, key: tuple):
        ng = len(self.grid_shape)
        grid_idx = [np.arange(s)[k] for s, k in zip(self.grid_shape, key[:ng], strict=True)]
        kept = tuple(np.atleast_1d(i) for i in grid_idx)
        combos = np.ravel_multi_index(np.ix_(*kept), self.grid_shape) if ng else np.zeros((), int)
        flat = np.asarray(combos).ravel()
        tail = tuple(key[ng:])
        out_shape = tuple(len(i) for i in kept)
        if flat.size == 0:
            vals = np.empty((0, *self.shape[ng:]), self.dtype)[(slice(None), *tail)]
            return vals.reshape(out_shape + vals.shape[1:])[self._squeeze(grid_idx)]
        uniq, inverse = np.unique(flat, return_inverse=True)
        contiguous = uniq[-1] - uniq[0] + 1 == uniq.size
        sel = slice(int(uniq[0]), int(uniq[-1]) + 1) if contiguous else uniq
        with self._lock, open_for_reading(self.path) as f:
            try:
                vals = f[self.name][(sel, *tail)]
                done = f["done"][sel].astype(bool) if self.masked else None
            except (OSError, KeyError, ValueError) as exc:
                raise ResultsFileError(
                    f"{self.path} is damaged: dataset '{self.name}' cannot be read "
                    f"({' '.join(str(exc).split())})"
                ) from None
        if done is not None and not done.all():
            vals = np.array(vals, copy=True)
            vals[~done] = _masked_fill(self.dtype)
        vals = vals[inverse].reshape(out_shape + vals.shape[1:])
        return vals[self._squeeze(grid_idx)]

    @staticmethod
    def _squeeze(grid_idx):
        """Drop the grid dimensions that an integer index selected."""
        return tuple(0 if np.ndim(i) == 0 else slice(None) for i in grid_idx)


def _lazy(path, name, grid_dims, grid_shape, ds, masked: bool, trailing_dims) -> xr.Variable:
    arr = _GridArray(path, name, grid_shape, ds.shape[1:], ds.dtype, masked)
    return xr.Variable(
        (*grid_dims, *trailing_dims), indexing.LazilyIndexedArray(arr), attrs=_attrs(ds)
    )


def _trailing_dims(ds) -> list[str]:
    return [Path(ds.dims[i][0].name).name if ds.dims[i] else f"dim_{i}" for i in range(1, ds.ndim)]


def _plain(g) -> bool:
    """A dimension of one axis named by it (not a zip group, not the scenarios)."""
    return len(g["axes"]) == 1 and str(g["dim"]) == str(g["axes"][0])


def open_sweep(path: str | Path, *, histories: bool = True) -> xr.Dataset:
    """The sweep file at ``path`` as a gridded, lazy ``xarray.Dataset`` (module docstring).

    ``histories=False`` leaves out the ``history_*`` variables. A damaged file or one that is
    not a sweep file is one ``ResultsFileError`` (the same checks as ``hafc inspect``)."""
    path = Path(path)
    with Results(path) as res:
        grid, shape = res.grid, tuple(res.shape)
        metric_names, history_names = res.metric_names, res.history_names
        root_attrs = res.attrs()
    # a dimension is named by its axis; a zip group's (and the scenarios', scenario_set.py)
    # by its own name, with each axis a coordinate along it
    dims = [str(g["axes"][0]) if _plain(g) else str(g["dim"]) for g in grid]
    coords: dict[str, xr.Variable] = {}
    variables: dict[str, xr.Variable] = {}
    with open_for_reading(path) as f:
        for g, dim in zip(grid, dims, strict=True):
            axes = [str(a) for a in g["axes"]]
            if _plain(g):
                coords[dim] = xr.Variable(dim, f[axes[0]][...], attrs=_attrs(f[axes[0]]))
            elif len(axes) == 1:  # one scenario parameter: its values are the dimension's scale
                coords[dim] = xr.Variable(dim, np.arange(int(g["size"])))
                coords[axes[0]] = xr.Variable(dim, f[dim][...], attrs=_attrs(f[dim]))
            else:
                coords[dim] = xr.Variable(dim, np.arange(int(g["size"])))
                for a in axes:
                    coords[a] = xr.Variable(dim, f[a][...], attrs=_attrs(f[a]))
        per_combination = (
            ["done"]
            + [n for n in f if n.startswith(PARAM_PREFIX)]
            + metric_names
            + ([HISTORY_PREFIX + h for h in history_names] if histories else [])
        )
        for name in per_combination:
            ds = f[name]
            trailing = _trailing_dims(ds)
            for d in trailing:
                if d not in coords and d in f and d != "combination":
                    coords[d] = xr.Variable(d, [as_text(x) for x in f[d][...]], attrs=_attrs(f[d]))
            if name == "done":  # the mask itself, read now (one byte a combination)
                variables[name] = xr.Variable(dims, f[name][...].astype(bool).reshape(shape))
            else:
                variables[name] = _lazy(path, name, dims, shape, ds, True, trailing)
        if ANALYSIS_GROUP in f:
            g = f[ANALYSIS_GROUP]
            for name in g:
                if name in _SCALES:
                    continue
                ds = g[name]
                trailing = _trailing_dims(ds)
                for d in trailing:
                    if d not in coords and d in g:
                        vals = [as_text(x) for x in g[d][...]]
                        coords[d] = xr.Variable(d, vals, attrs=_attrs(g[d]))
                out = name if name not in variables and name not in coords else f"analysis_{name}"
                h5name = f"{ANALYSIS_GROUP}/{name}"
                variables[out] = _lazy(path, h5name, dims, shape, ds, True, trailing)
    return xr.Dataset(variables, coords=coords, attrs=_root_attrs(root_attrs, path))


def _root_attrs(attrs: dict, path: Path) -> dict:
    keep = {k: v for k, v in attrs.items() if isinstance(v, str | int | float)}
    keep["source"] = str(path)
    keep["Conventions"] = "CF-1.10 (units and long_name where the file gives them)"
    return keep


def open_tune(path: str | Path) -> xr.Dataset:
    """A tune file (``hafc tune -o``) as an ``xarray.Dataset`` over ``iteration`` and ``start``.

    Variables: ``x`` (coordinates of the search), ``params`` (the parameters they stand for),
    ``objective``, ``quantities``, ``violation``, ``lagrangian``, ``grad_norm``, ``status``,
    ``feasible``, ``multipliers``, ``seconds``; the objective map (``map_*``, over ``map_x`` and
    ``map_y``) where the file has one; the best point and the check as JSON attributes."""
    from hafc_jax.io.tune_store import read_tune

    t = read_tune(path)
    names, quantities, constraints = t["names"], t["quantities"], t["constraints"]
    it = t["iterates"]
    n_iter = int(it["objective"].shape[0])
    n_start = int(it["objective"].shape[1]) if it["objective"].ndim > 1 else 1
    dims_of = {
        "x": ("iteration", "start", "parameter"),
        "params": ("iteration", "start", "parameter"),
        "quantities": ("iteration", "start", "quantity"),
        "violation": ("iteration", "start", "constraint"),
        "multipliers": ("iteration", "start", "constraint"),
        "seconds": ("iteration",),
    }
    data = {}
    for k, v in it.items():
        d = dims_of.get(k, ("iteration", "start")[: v.ndim])
        if len(d) != v.ndim:
            d = ("iteration", "start", *[f"{k}_dim{i}" for i in range(2, v.ndim)])[: v.ndim]
        data[k] = (d, v.astype(bool) if k == "feasible" else v)
    coords = {
        "iteration": np.arange(n_iter),
        "start": np.arange(n_start),
        "parameter": list(names),
        "quantity": list(quantities),
        "constraint": list(constraints),
    }
    if "map" in t:
        m = t["map"]
        coords["map_x"] = np.asarray(m["x"])
        coords["map_y"] = np.asarray(m["y"])
        for k, v in m.items():
            if k not in ("x", "y") and np.ndim(v) == 2:
                data[f"map_{k}"] = (("map_x", "map_y"), v.astype(bool) if k == "feasible" else v)
    attrs = {
        k: (json.dumps(v) if isinstance(v, list | dict) else v)
        for k, v in t.items()
        if k not in ("iterates", "map") and isinstance(v, str | int | float | list | dict)
    }
    attrs["source"] = str(path)
    attrs["limits"] = json.dumps(t["limits"])
    return xr.Dataset(data, coords=coords, attrs=attrs)
