"""The tuner's HDF5 file (``hafc tune -o OUT.h5``): every start's iterates, streamed.

Layout (attrs ``kind = "hafc-tune"``, ``spec_toml``, ``names``, ``coords``, ``quantities``,
``constraints`` (names), ``limits``, ``method``, ``optimizer``):

- ``iterates/``: datasets with the iteration first, grown by one row per iteration and flushed:
  ``x (T, N, n)`` coordinates, ``params (T, N, n)``, ``objective (T, N)``, ``quantities
  (T, N, k)``, ``violation (T, N, c)`` (normalised constraints, feasible <= 0), ``lagrangian``,
  ``grad_norm``, ``status``, ``feasible``, ``multipliers (T, N, c)``, ``seconds (T,)``; with
  a ``[scenarios]`` set (tuning/scenarios.py) ``objective`` is the reduced one, ``quantities``
  the worst over the scenarios, ``violation`` and ``multipliers`` have a column per constraint
  and scenario (constraint-major), and ``scenario_quantities (T, N, S, k)`` and
  ``scenario_status (T, N, S)`` keep every scenario; attrs ``scenarios`` (labels, JSON),
  ``excluded`` (the set's scenarios that do not trim) and ``reduce``;
- ``best`` (attrs, JSON ``best``), ``verify`` (JSON: each check by simulation of ``[tune]
  verify``, its limit, point and verdict, and the limits in use at the end against the
  spec's) and ``check`` (attrs, JSON ``check``): written at the end;
- ``map/`` (optional): ``x``, ``y`` (coordinates of two parameters), ``objective (n, n)``,
  ``feasible (n, n)``, one dataset per quantity: the objective map the plot draws paths over.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

KIND = "hafc-tune"
_ROW_KEYS = ("x", "params", "objective", "quantities", "violation", "lagrangian", "grad_norm",
             "status", "feasible", "multipliers", "seconds",
             "scenario_quantities", "scenario_status")  # fmt: skip


class TuneWriter:
    """Create ``path`` and stream rows into it (a context manager)."""

    def __init__(self, path: str | Path, spec, *, overwrite: bool = False):
        path = Path(path)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists (use --overwrite)")
        self.f = h5py.File(path, "w")
        a = self.f.attrs
        a["kind"] = KIND
        a["spec_toml"] = spec.source_toml
        a["name"] = spec.name
        a["names"] = json.dumps(list(spec.names))
        a["coords"] = json.dumps(list(spec.coords))
        a["quantities"] = json.dumps(list(spec.quantities()))
        a["constraints"] = json.dumps(list(spec.tune.constraints))
        a["limits"] = json.dumps(list(spec.tune.constraints.values()))
        a["method"] = spec.tune.method
        a["optimizer"] = spec.tune.optimizer
        self.g = self.f.create_group("iterates")
        self.path = path

    def append(self, row: dict) -> None:
        for k in (k for k in _ROW_KEYS if k in row):
            v = np.asarray(row[k])
            if v.dtype == bool:
                v = v.astype(np.int8)
            if k not in self.g:
                self.g.create_dataset(k, data=v[None], maxshape=(None, *v.shape), chunks=True)
            else:
                d = self.g[k]
                d.resize(d.shape[0] + 1, axis=0)
                d[-1] = v
        self.f.flush()

    def write_json(self, name: str, value) -> None:
        self.f.attrs[name] = json.dumps(value, default=float)
        self.f.flush()

    def write_map(self, m: dict) -> None:
        g = self.f.require_group("map")
        for k, v in m.items():
            v = np.asarray(v)
            if v.dtype == bool:
                v = v.astype(np.int8)
            if v.ndim and v.dtype.kind in "fiu":
                if k in g:
                    del g[k]
                g.create_dataset(k, data=v)
        self.f.flush()

    def close(self) -> None:
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def is_tune_file(path: str | Path) -> bool:
    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("kind", "") == KIND
    except OSError:
        return False


def read_tune(path: str | Path) -> dict:
    """Everything in a tune file as NumPy arrays and Python values; a damaged or foreign file
    is one ``ResultsFileError``."""
    from .hdf5 import ResultsFileError

    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("kind", "") != KIND:
                raise ResultsFileError(f"{path} is not a tune file")
            out = {k: (json.loads(v) if k in ("names", "coords", "quantities", "constraints",
                                              "limits", "best", "check", "verify", "scenarios",
                                              "excluded", "reduce", "timings") else v)
                   for k, v in f.attrs.items()}  # fmt: skip
            out["iterates"] = {k: np.asarray(d) for k, d in f["iterates"].items()}
            if "map" in f:
                out["map"] = {k: np.asarray(d) for k, d in f["map"].items()}
    except (OSError, KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, ResultsFileError):
            raise
        why = " ".join(str(exc).split())
        raise ResultsFileError(f"{path} is a damaged tune file: {why}") from None
    for k in ("x", "objective", "status", "quantities"):  # what the figure draws
        if k not in out["iterates"]:
            raise ResultsFileError(f"{path} is a damaged tune file: iterates/{k} is missing")
    for k in ("names", "coords", "quantities", "constraints", "limits"):
        if not isinstance(out.get(k), list):
            raise ResultsFileError(f"{path} is a damaged tune file: attribute {k} is not a list")
    return out
