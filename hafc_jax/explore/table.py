"""A sweep file's per-combination quantities as one flat table (``hafc inspect --csv`` and
``--parquet``, the report's data): a row per combination with its grid axes, done, status,
every metric and every analysis field, one column per rate axis where it has one (``ise:q``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..parameters import GROUP_OF


def quantities(ds, grid: list[str]) -> dict[str, np.ndarray]:
    """Every per-combination quantity of ``ds`` (``open_sweep``) as a flat float64 array in
    combination order: metrics and analysis fields over the ``grid`` with at most a ``rate`` or
    ``surface`` dimension beside it (``name:q``, ``name:rudder``)."""
    out = {}
    for name, var in ds.data_vars.items():
        if name == "done" or name.startswith(("history_", "param_")):
            continue
        extra = [d for d in var.dims if d not in grid]
        if var.dtype.kind not in "biuf" or extra not in ([], ["rate"], ["surface"]):
            continue
        vals = np.asarray(var.transpose(*grid, *extra).values, np.float64)
        flat = vals.reshape(int(np.prod(vals.shape[: len(grid)])), -1)
        if extra:
            for k, r in enumerate(ds[extra[0]].values):
                out[f"{name}:{r}"] = flat[:, k]
        else:
            out[name] = flat[:, 0]
    return out


def table(path: str | Path) -> dict[str, np.ndarray]:
    """``table_of`` the sweep file at ``path``."""
    from .dataset import open_sweep

    return table_of(open_sweep(path, histories=False))


def table_of(ds) -> dict[str, np.ndarray]:
    """Columns ``combination``, each grid axis (zip members included), ``done``, then every
    quantity (``quantities``, ``status`` among them), in combination order."""
    grid = list(ds["done"].dims)
    n = int(np.prod([ds.sizes[d] for d in grid]))
    cols = {"combination": np.arange(n)}
    for name in ds.data_vars:
        if name.startswith("param_") and ds[name].dims == tuple(grid):
            axis = name.removeprefix("param_")
            stem = GROUP_OF.get(axis)  # a per-axis group swept as one axis: by its stem
            if stem in ds.coords and stem in grid and stem not in cols:
                cols[stem] = ds[name].values.reshape(n)
            elif axis in ds.coords:  # the grid's own axes first
                cols[axis] = ds[name].values.reshape(n)
    cols["done"] = ds["done"].values.reshape(n).astype(int)
    cols.update(quantities(ds, grid))
    return cols


def write_csv(path: str | Path, out: str | Path) -> Path:
    """The table as CSV (values written with ``repr``: float64 round-trips exactly)."""
    cols = table(path)
    out = Path(out)
    tmp = out.with_name(out.name + ".partial")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        for row in zip(*cols.values(), strict=True):
            w.writerow([repr(float(v)) if isinstance(v, float | np.floating) else int(v)
                        for v in row])  # fmt: skip
    tmp.replace(out)
    return out


def write_parquet(path: str | Path, out: str | Path) -> Path:
    """The table as Apache Parquet (pyarrow): the columns of ``table`` with their dtypes (the
    quantities, ``status`` among them, are float64 as in the CSV and the report; ``combination``
    and ``done`` integers), so every value round-trips exactly. pyarrow is an optional
    dependency (``pip install -e ".[parquet]"``)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError(
            'Parquet needs pyarrow: pip install -e ".[parquet]" (or pyarrow); --csv needs nothing'
        ) from None
    cols = table(path)
    out = Path(out)
    arrays = {k: pa.array(np.asarray(v)) for k, v in cols.items()}
    tmp = out.with_name(out.name + ".partial")
    pq.write_table(pa.table(arrays), tmp)
    tmp.replace(out)
    return out
