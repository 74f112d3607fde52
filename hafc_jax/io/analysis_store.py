"""The ``analysis/`` group of a sweep results file (``hafc analyze``; schema in docs/analysis.md).

Written as ``analysis_tmp`` (deleted first if a previous run left one), then the old
``analysis`` group is unlinked and ``analysis_tmp`` renamed into place. The sweep's own
datasets are never opened for writing, so an interrupted analyze leaves them intact and at
worst an ``analysis_tmp`` group (ignored, replaced next time) or no analysis.

The group carries its own dimension scales (``combination``, ``rate``, ``root``, ``coef``), so
``xarray.open_dataset(path, engine="h5netcdf", group="analysis")`` opens it on its own, and the
root group still opens as before.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from .hdf5 import (
    SCHEMA,
    ResultsFileError,
    _open_for_reading,
    _superblock,
    _take_lock,
    _truncated_message,
)

GROUP = "analysis"
TMP_GROUP = "analysis_tmp"
ANALYSIS_SCHEMA = "hafc-jax-analysis/1"


# the aircraft's closed loop (analysis/aircraft_margins.py): which fields are per surface
# (broken at an actuator input) and which per closed-loop mode
_PER_SURFACE = ("aircraft_inputs_", "aircraft_disk_")
# the dimension scales the group holds (datasets that are not fields)
SCALES = ("combination", "rate", "surface", "mode", "root", "coef")
_PER_MODE = ("aircraft_eig_",)


def _dims(name: str, arr: np.ndarray) -> tuple[str, ...]:
    if arr.ndim == 1:
        return ("combination",)
    if arr.ndim == 2 and name.startswith(_PER_MODE):
        return ("combination", "mode")
    if arr.ndim == 2 and name.startswith(_PER_SURFACE):
        return ("combination", "surface")
    if arr.ndim == 2:
        return ("combination", "rate")
    if arr.ndim == 3:
        return ("combination", "rate", "coef" if arr.shape[-1] == 4 else "root")
    raise ValueError(f"analysis field {name!r} has unsupported shape {arr.shape}")


SURFACE_LABELS = ("aileron", "elevator", "rudder")


def component_labels(name: str, arr: np.ndarray) -> tuple[str, ...] | None:
    """The labels of a per-combination field's second axis (p, q, r or the surfaces); None for
    a field per closed-loop mode, root or coefficient."""
    dims = _dims(name, np.asarray(arr))
    if len(dims) != 2:
        return None
    return {"rate": ("p", "q", "r"), "surface": SURFACE_LABELS}.get(dims[1])


def _fill(dtype) -> float | int:
    return np.nan if np.dtype(dtype).kind == "f" else -1


def write_analysis(
    path: str | Path,
    rows: np.ndarray,
    fields: Mapping[str, np.ndarray],
    field_attrs: Mapping[str, Mapping[str, str]],
    group_attrs: Mapping[str, object],
) -> None:
    """Store ``fields`` (each ``(len(rows), ...)``) at combinations ``rows`` of the file.

    Other combinations get NaN (floats) or -1 (integers). Replaces any previous analysis.
    """
    path = Path(path)
    rows = np.asarray(rows, np.int64)
    lock = _take_lock(path)  # a running sweep's file is not written beside it
    try:
        sb = _superblock(path)
        if sb.truncated:
            raise ResultsFileError(_truncated_message(path, sb))
        if sb.open_for_writing:
            raise ResultsFileError(
                f"{path} was left open by a sweep that was killed; finish it with `hafc sweep "
                f"SPEC -o {path} --resume` first, then analyse it"
            )
        try:
            f = h5py.File(path, "a")
        except OSError as exc:
            raise ResultsFileError(
                f"cannot open {path} for writing: {' '.join(str(exc).split())}"
            ) from None
        with f:
            _write(f, path, rows, fields, field_attrs, group_attrs)
    finally:
        lock.release()


def _write(f, path, rows, fields, field_attrs, group_attrs) -> None:
    if f.attrs.get("schema") != SCHEMA:
        raise ResultsFileError(f"{path} is not a hafc-jax sweep file")
    n = int(f["combination"].shape[0])
    if TMP_GROUP in f:
        del f[TMP_GROUP]
    g = f.create_group(TMP_GROUP)
    scales = {}
    for name, data in (
        ("combination", np.arange(n, dtype=np.int64)),
        ("rate", np.array(["p", "q", "r"], dtype=object)),
        ("surface", np.array(SURFACE_LABELS, dtype=object)),
        ("root", np.arange(3, dtype=np.int64)),
        ("coef", np.arange(4, dtype=np.int64)),
    ):
        kw = {"dtype": h5py.string_dtype()} if data.dtype == object else {}
        ds = g.create_dataset(name, data=data, **kw)
        ds.make_scale(name)
        scales[name] = ds
    scales["coef"].attrs["long_name"] = "polynomial coefficient, highest power first"
    scales["root"].attrs["long_name"] = "root number (exact roots, companion matrix)"
    for name, arr in fields.items():
        arr = np.asarray(arr)
        if arr.dtype == bool:
            arr = arr.astype(np.int8)
        if np.iscomplexobj(arr):
            raise ValueError(f"analysis field {name!r} is complex; store real/imag parts")
        full = np.full((n, *arr.shape[1:]), _fill(arr.dtype), dtype=arr.dtype)
        full[rows] = arr
        ds = g.create_dataset(name, data=full)
        dims = _dims(name, full)
        if "mode" in dims and "mode" not in scales:
            scales["mode"] = g.create_dataset("mode", data=np.arange(full.shape[1]))
            scales["mode"].make_scale("mode")
            scales["mode"].attrs["long_name"] = "closed-loop mode, by real part descending"
        for i, d in enumerate(dims):
            ds.dims[i].attach_scale(scales[d])
        for k, v in field_attrs.get(name, {}).items():
            ds.attrs[k] = v
    g.attrs["schema"] = ANALYSIS_SCHEMA
    g.attrs["analysed_combinations"] = int(rows.size)
    for k, v in group_attrs.items():
        g.attrs[k] = v
    f.flush()
    if GROUP in f:
        del f[GROUP]
    f.move(TMP_GROUP, GROUP)
    f.flush()


def read_analysis(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    """``(fields, group_attrs)`` of the file's ``analysis`` group (scales left out)."""
    with _open_for_reading(path) as f:
        if GROUP not in f:
            raise ResultsFileError(f"{path} has no analysis group; run `hafc analyze {path}`")
        g = f[GROUP]
        scales = set(SCALES)
        fields = {k: g[k][...] for k in g if k not in scales}
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in g.attrs.items()}
    return fields, attrs


def read_analysis_with_attrs(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
    """``(fields, field_attrs)``: the analysis group's datasets and each one's attributes
    (``long_name``, ``equation``), for figures that label what they draw."""
    with _open_for_reading(path) as f:
        if GROUP not in f:
            raise ResultsFileError(f"{path} has no analysis group; run `hafc analyze {path}`")
        g = f[GROUP]
        scales = set(SCALES)
        fields, attrs = {}, {}
        for k in g:
            if k in scales:
                continue
            fields[k] = g[k][...]
            attrs[k] = {
                a: (v.decode() if isinstance(v, bytes) else str(v))
                for a, v in g[k].attrs.items()
                if a in ("long_name", "equation")
            }
    return fields, attrs
