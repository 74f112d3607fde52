"""The sweep results file (schema: docs/hdf5.md). The only module that imports h5py.

Writing is crash-safe by construction: the file is built at full size under a temporary name
and renamed into place, then each chunk's data is written and flushed *before* its done-mask
entries are set and flushed. A crash leaves at worst some rows written but not marked done;
``--resume`` recomputes exactly the rows whose done entry is 0, so a finished combination is
never lost and never written twice.
"""

from __future__ import annotations

import errno
import io
import json
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..parameters import AXIS_GROUPS, FIELDS, GROUP_OF, HISTORY_OUTPUTS, METRICS
from .lock import LockedError, WriterLock, live_writer, read_holder
from .superblock import SuperblockError, clear_status_flags, read_superblock

SCHEMA = "hafc-jax-sweep/1"
HISTORY_PREFIX = "history_"
PARAM_PREFIX = "param_"
INDEX_PREFIX = "index_"
TIME_FIELD = "t"  # the History field that becomes the `time` coordinate

# Names and labels of the trailing (per-run) dimensions of known fields; anything else of
# length 3 is taken as per rate axis [p, q, r], and other lengths get `<field>_dim<i>`.
RATE_LABELS = ("p", "q", "r")
SURFACE_LABELS = ("aileron", "elevator", "rudder")
# Selected weights of the closed loop's History (docs/design.md); used only when the size fits.
WEIGHT_DIRECT_LABELS = ("W[q,q]", "W[q,delta_e]")
WEIGHT_INDIRECT_LABELS = ("dA1[q,q]", "dB[q,delta_e]")
_LABELLED_DIMS = {
    "rate": RATE_LABELS,
    "surface": SURFACE_LABELS,
    "weight_direct": WEIGHT_DIRECT_LABELS,
    "weight_indirect": WEIGHT_INDIRECT_LABELS,
}
_KNOWN_COMPONENT_DIMS = {
    "surfaces": ("surface",),
    "weights_direct_selected": ("weight_direct",),
    "weights_indirect_selected": ("weight_indirect",),
}
# Rows per HDF5 chunk: about 1 MiB of data, at most this many rows.
_CHUNK_BYTES = 1024**2
_MAX_CHUNK_ROWS = 4096


class ResultsFileError(ValueError):
    """A results file that cannot be used as asked (exists, mismatched, not ours); one line."""


@dataclass(frozen=True)
class FieldLayout:
    """A per-combination dataset: ``name`` with shape (N, *shape) and the dims after N."""

    name: str
    shape: tuple[int, ...]
    dtype: str
    dims: tuple[str, ...]


@dataclass(frozen=True)
class Layout:
    """Everything needed to create the file at full size before any run."""

    n: int
    grid_dims: tuple[tuple[str, tuple[str, ...], int], ...]  # (dim name, axes, size)
    grid_values: Mapping[str, np.ndarray]
    params: tuple[FieldLayout, ...]
    metrics: tuple[FieldLayout, ...]
    history: tuple[FieldLayout, ...]
    n_time: int | None
    component_dims: Mapping[str, int] = field(default_factory=dict)
    # every chunk written (with the fill value) when the file is made, histories uncompressed:
    # later writes overwrite in place and never allocate, so a file system that fills up fails
    # the creation, not a write that a compressed chunk's move would half-lose (the cluster's
    # shards, io/shards.py)
    preallocate: bool = False


def _storable(dtype) -> str:
    dt = np.dtype(dtype)
    if dt == np.bool_:
        return "uint8"  # no boolean datasets (netCDF has none)
    if dt.kind == "c":
        raise ResultsFileError(f"complex outputs cannot be stored (dtype {dt}); split them")
    return dt.str


def _component_dims(name: str, shape: tuple[int, ...], sizes: dict[str, int]) -> tuple[str, ...]:
    dims = list(_KNOWN_COMPONENT_DIMS.get(name, ()))[: len(shape)]
    for i in range(len(dims), len(shape)):
        dims.append("rate" if shape[i] == 3 else f"{name}_dim{i}")
    for i, (d, n) in enumerate(zip(dims, shape, strict=True)):
        if sizes.setdefault(d, n) != n:  # a clash of sizes: give this field its own dimension
            dims[i] = f"{name}_dim{i}"
            sizes[dims[i]] = n
    return tuple(dims)


def make_layout(
    *,
    grid_dims,
    grid_values,
    param_dtypes: Mapping[str, object],
    metric_shapes: Mapping[str, tuple[tuple[int, ...], object]],
    history_shapes: Mapping[str, tuple[tuple[int, ...], object]] | None,
) -> Layout:
    """Build the layout from per-run shapes (batch axis removed) of Metrics and History.

    ``history_shapes=None`` stores no histories. History fields lead with time; the field
    ``t`` becomes the ``time`` coordinate instead of a per-combination dataset.
    """
    n = int(np.prod([size for _, _, size in grid_dims], dtype=np.int64))
    sizes: dict[str, int] = {}
    params = tuple(
        FieldLayout(PARAM_PREFIX + k, (), _storable(v), ()) for k, v in param_dtypes.items()
    )
    metrics = tuple(
        FieldLayout(k, tuple(s), _storable(dt), _component_dims(k, tuple(s), sizes))
        for k, (s, dt) in metric_shapes.items()
    )
    history: list[FieldLayout] = []
    n_time = None
    if history_shapes:
        if TIME_FIELD in history_shapes:
            n_time = int(history_shapes[TIME_FIELD][0][0])
        for k, (s, dt) in history_shapes.items():
            if k == TIME_FIELD:
                continue
            s = tuple(s)
            if n_time is None:
                n_time = s[0]
            if not s or s[0] != n_time:
                raise ResultsFileError(f"history field '{k}' of shape {s} does not lead with time")
            dims = ("time",) + _component_dims(k, s[1:], sizes)
            history.append(FieldLayout(HISTORY_PREFIX + k, s, _storable(dt), dims))
    return Layout(
        n=n,
        grid_dims=tuple((d, tuple(a), int(s)) for d, a, s in grid_dims),
        grid_values={k: np.asarray(v) for k, v in grid_values.items()},
        params=params,
        metrics=metrics,
        history=tuple(history),
        n_time=n_time,
        component_dims=sizes,
    )


def _fill(dtype: str):
    dt = np.dtype(dtype)
    if dt.kind == "f":
        return np.nan
    if dt.kind == "i":
        return -1  # e.g. status -1: not run
    return 0


def _preallocate(ds: h5py.Dataset, fill) -> None:
    """Write every chunk of ``ds`` with ``fill`` now (``Layout.preallocate``): one low-level
    write of the whole dataset, not a row write (``Dataset.__setitem__``) of the file's data."""
    ds.id.write(h5py.h5s.ALL, h5py.h5s.ALL, np.full(ds.shape, fill, dtype=ds.dtype))


def _scale(f: h5py.File, name: str, data, **kw) -> h5py.Dataset:
    ds = f.create_dataset(name, data=data, **kw)
    ds.make_scale(name)
    return ds


def _create(path: Path, layout: Layout, attrs: Mapping[str, object], batch_size: int) -> None:
    """The file at ``path``, built by HDF5 in place, or, for a preallocated layout, built in
    memory and written with plain writes (``_write_image``)."""
    if not layout.preallocate:
        with h5py.File(path, "w", libver="latest") as f:
            _build(f, layout, attrs, batch_size)
        return
    image = io.BytesIO()
    with h5py.File(image, "w", libver="latest") as f:
        _build(f, layout, attrs, batch_size)
    _write_image(path, image.getbuffer())


def _write_image(path: Path, image) -> None:
    """``image`` (a whole HDF5 file) written to ``path``, its blocks reserved first. Why: on a
    file system that fills up while HDF5 writes (a 64 kB tmpfs, as root: a real ENOSPC),
    HDF5 fails inside the close that h5py runs from a destructor, the error is ignored there
    and the process later dies of SIGSEGV or SIGBUS in HDF5 (seen in tests/test_cluster_faults.py:
    Dask workers killed by signal 11, the block given up as KilledWorker). Here the full disk is
    an OSError (ENOSPC) from ``posix_fallocate`` or ``write``, before any row is computed, and
    HDF5 never meets it; the shard's later writes overwrite preallocated chunks in place."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        if hasattr(os, "posix_fallocate"):
            try:
                os.posix_fallocate(fd, 0, len(image))
            except OSError as exc:  # a file system without fallocate: the writes will tell
                if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                    raise
        view = memoryview(image)
        while view:
            view = view[os.write(fd, view) :]
        os.fsync(fd)
    finally:
        os.close(fd)


def _build(f: h5py.File, layout: Layout, attrs: Mapping[str, object], batch_size: int) -> None:
    scales = _create_scales(f, layout)
    for fl in layout.params:
        _create_field(f, layout, fl, scales, attrs, batch_size, compress=False)
    for fl in layout.metrics:
        _create_field(f, layout, fl, scales, attrs, batch_size, compress=False)
    for fl in layout.history:
        _create_field(f, layout, fl, scales, attrs, batch_size, compress=not layout.preallocate)
    done = f.create_dataset(
        "done", shape=(layout.n,), dtype="uint8", fillvalue=0, chunks=(min(layout.n, 65536),)
    )
    if layout.preallocate:
        _preallocate(done, 0)
    done.dims[0].attach_scale(scales["combination"])
    done.attrs["long_name"] = "1 where the combination's outputs are written (crash-safe)"

    f.attrs["schema"] = SCHEMA
    f.attrs["grid_dims"] = [d for d, _, _ in layout.grid_dims]
    f.attrs["grid_shape"] = np.array([s for _, _, s in layout.grid_dims], dtype=np.int64)
    f.attrs["grid_json"] = json.dumps(
        [{"dim": d, "axes": list(a), "size": s} for d, a, s in layout.grid_dims]
    )
    f.attrs["metric_names"] = [fl.name for fl in layout.metrics] or [""]
    f.attrs["history_names"] = [fl.name for fl in layout.history] or [""]
    for k, v in attrs.items():
        f.attrs[k] = v


def _create_scales(f: h5py.File, layout: Layout) -> dict:
    """The dimension scales (combination, the grid's dims with their axes, the components'
    dims, time) and the grid-index datasets; returns the scales by dim name."""
    comb = _scale(f, "combination", np.arange(layout.n, dtype=np.int64))
    comb.attrs["long_name"] = "combination number: C-order ravel of the grid (grid_shape)"
    for dim, axes, size in layout.grid_dims:
        if len(axes) == 1:
            sc = _scale(f, dim, layout.grid_values[axes[0]])
        else:
            sc = _scale(f, dim, np.arange(size, dtype=np.int64))
            for a in axes:
                ds = f.create_dataset(a, data=layout.grid_values[a])
                ds.dims[0].attach_scale(sc)
    scales = {"combination": comb}
    for d, size in layout.component_dims.items():
        labels = _LABELLED_DIMS.get(d)
        if labels is not None and len(labels) == size:
            labels = np.array(labels, dtype=object)
            scales[d] = _scale(f, d, labels, dtype=h5py.string_dtype())
        else:
            scales[d] = _scale(f, d, np.arange(size, dtype=np.int64))
    if layout.n_time is not None:
        t = _scale(f, "time", np.full(layout.n_time, np.nan))
        t.attrs["units"], t.attrs["long_name"] = HISTORY_OUTPUTS[TIME_FIELD]  # the history's t
        scales["time"] = t
    for dim, _, _ in layout.grid_dims:
        ds = f.create_dataset(
            INDEX_PREFIX + dim,
            shape=(layout.n,),
            dtype="int32",
            fillvalue=-1,
            chunks=(min(layout.n, _MAX_CHUNK_ROWS),),
        )
        ds.dims[0].attach_scale(comb)
        if layout.preallocate:
            _preallocate(ds, -1)
    return scales


def _create_field(f, layout: Layout, fl: FieldLayout, scales: dict, attrs, batch_size: int,
                  compress: bool):  # fmt: skip
    """One field's dataset: chunks of about ``_CHUNK_BYTES`` (a batch of rows for wide rows),
    its scales, units, labels and gradient attributes."""
    row = int(np.prod(fl.shape, dtype=np.int64)) * np.dtype(fl.dtype).itemsize
    rows = max(
        1,
        min(
            layout.n,
            _MAX_CHUNK_ROWS,
            batch_size if row > 64 else layout.n,
            _CHUNK_BYTES // max(row, 1),
        ),
    )
    kw = {"compression": "gzip", "compression_opts": 1, "shuffle": True} if compress else {}
    ds = f.create_dataset(
        fl.name,
        shape=(layout.n, *fl.shape),
        dtype=fl.dtype,
        chunks=(rows, *fl.shape),
        fillvalue=_fill(fl.dtype),
        **kw,
    )
    for i, d in enumerate(("combination",) + fl.dims):
        ds.dims[i].attach_scale(scales[d])
    _label(ds, fl.name)
    _gradient_attrs(ds, fl.name, attrs)
    if layout.preallocate:
        _preallocate(ds, _fill(fl.dtype))
    return ds


# [output] gradients (hafc_jax/sweep/gradients.py): the objective and dJ/dln(p) datasets
OBJECTIVE_DATASET = "objective"
GRADIENT_PREFIX = "dobjective_dln_"


def _label(ds, name: str) -> None:
    """``units`` and ``long_name`` of a metric (``parameters.METRICS``), a history output
    (``parameters.HISTORY_OUTPUTS``) or a run parameter's column (``param_<field>``: the
    registry's unit and label) where the registry has them."""
    field = FIELDS.get(name.removeprefix(PARAM_PREFIX)) if name.startswith(PARAM_PREFIX) else None
    output = name.removeprefix(HISTORY_PREFIX) if name.startswith(HISTORY_PREFIX) else None
    if name in METRICS:
        ds.attrs["units"], ds.attrs["long_name"] = METRICS[name]
    elif output in HISTORY_OUTPUTS:
        ds.attrs["units"], ds.attrs["long_name"] = HISTORY_OUTPUTS[output]
    elif field is not None:
        if field.unit:  # the registry leaves it empty where no unit is stated (the rates)
            ds.attrs["units"] = field.unit
        ds.attrs["long_name"] = field.label


def _gradient_attrs(ds, name: str, attrs: Mapping[str, object]) -> None:
    """units/long_name of the objective and gradient datasets (with the ISE's default
    weights J is in (rad/s)^2 s; the root attribute objective_json gives its terms)."""
    if "gradients" not in attrs:
        return
    if name == OBJECTIVE_DATASET:
        ds.attrs["units"] = "(rad/s)^2 s"
        ds.attrs["long_name"] = "objective J (tuning.Objective, root attribute objective_json)"
    elif name.startswith(GRADIENT_PREFIX):
        p = name.removeprefix(GRADIENT_PREFIX)
        ds.attrs["units"] = "(rad/s)^2 s"
        ds.attrs["long_name"] = f"dJ/dln({p}): derivative of the objective per unit of ln({p})"
        ds.attrs["parameter"] = p


class SweepWriter:
    """Writes chunks into a results file created at full size (see module docstring)."""

    def __init__(self, f: h5py.File, lock: WriterLock | None = None, recovered=None):
        # Single-writer/multiple-reader mode: every dataset exists at full size already, so the
        # writer only writes data, and `hafc inspect`/`plot` can read a sweep that is running.
        self._lock = lock
        try:
            f.swmr_mode = True
            self._time_set = "time" not in f or bool(np.isfinite(f["time"][...]).all())
        except BaseException:
            f.close()
            if lock is not None:
                lock.release()
            raise
        self._f = f
        self._checked_names = None  # the metric names last checked against the file's
        # the dead writer whose file this one took over (its flags cleared), else None
        self.recovered = recovered

    @classmethod
    def create(
        cls,
        path: str | Path,
        layout: Layout,
        attrs: Mapping[str, object],
        *,
        batch_size: int,
        overwrite: bool = False,
    ) -> SweepWriter:
        path = Path(path)
        if path.exists() and not overwrite:
            raise ResultsFileError(
                f"{path} exists; pass --resume to continue it or --overwrite to replace it"
            )
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = _take_lock(path)  # a live writer's file is never replaced, not even by --overwrite
        tmp = path.with_name(path.name + ".partial")
        try:
            _create(tmp, layout, attrs, batch_size)
            # Opened and in SWMR mode before it gets its name: a reader never finds the file
            # open for writing without SWMR (HDF5 then refuses every reader, errno 11). The open
            # handle follows the rename.
            writer = cls(_open_for_writing(tmp), lock)
        except BaseException:
            tmp.unlink(missing_ok=True)
            lock.release()
            raise
        try:
            os.replace(tmp, path)  # the file appears complete or not at all
        except BaseException:
            writer.close()
            tmp.unlink(missing_ok=True)
            raise
        return writer

    @classmethod
    def resume(cls, path: str | Path, spec_hash: str, explain=None) -> SweepWriter:
        """Open an existing file for resuming; refuse (touching nothing) if it is not ours or
        was made by a different spec/config. ``explain(attrs) -> str``, if given, says what
        differs (from the file's root attributes), for the refusal's message."""
        path = Path(path)
        lock = _take_lock(path)
        try:
            sb = _superblock(path)
            if sb.truncated:
                raise ResultsFileError(_truncated_message(path, sb) + "; it cannot be resumed")
            stored = read_attr(path, "spec_hash")
            if stored != spec_hash:
                why = ""
                if explain is not None:
                    with _open_for_reading(path) as f:
                        attrs = {
                            k: f.attrs[k] for k in ("spec_json", "config_json") if k in f.attrs
                        }
                    why = explain({k: as_text(v) for k, v in attrs.items()})
                what = why or (
                    f"was written by a different sweep spec or base config, or by another version"
                    f" of hafc-jax that hashed them otherwise (spec hash {str(stored)[:12]} != "
                    f"{spec_hash[:12]})"
                )
                raise ResultsFileError(
                    f"{path} {what}; nothing was changed. --resume needs the same spec, "
                    "overrides (--set) and base config; use --overwrite to start again or "
                    "another -o"
                )
            recovered = None
            if sb.open_for_writing:
                # We hold the lock, so the writer that left the flags set is dead (killed):
                # clear them, as h5clear -s would, and carry on where it stopped.
                recovered = lock.previous or read_holder(path)
                try:
                    clear_status_flags(path)
                except SuperblockError as exc:
                    raise ResultsFileError(f"{path} cannot be repaired: {exc}") from None
                recovered = recovered or "an unknown writer"
            f = _open_for_writing(path)
        except BaseException:
            lock.release()
            raise
        return cls(f, lock, recovered)

    @property
    def done(self) -> np.ndarray:
        return self._f["done"][...]

    def write_chunk(
        self,
        combos: np.ndarray,
        params: Mapping[str, np.ndarray],
        metrics: Mapping[str, np.ndarray],
        history: Mapping[str, np.ndarray] | None,
        grid_index: Mapping[str, np.ndarray],
        time: np.ndarray | None = None,
    ) -> None:
        """Write the rows ``combos`` (sorted, unique), flush, then mark them done and flush.
        Rows whose metrics are not the file's (a file of an engine with other outputs, e.g. of
        an older hafc-jax, resumed) are refused before anything is written."""
        f = self._f
        combos = np.asarray(combos, dtype=np.int64)
        if len(combos) == 0:
            return
        self._check_outputs(metrics)
        contiguous = combos[-1] - combos[0] + 1 == len(combos)
        sel = slice(int(combos[0]), int(combos[-1]) + 1) if contiguous else combos
        for k, v in params.items():
            f[PARAM_PREFIX + k][sel] = v
        for k, v in grid_index.items():
            f[INDEX_PREFIX + k][sel] = v
        for k, v in metrics.items():
            f[k][sel] = v
        for k, v in (history or {}).items():
            if HISTORY_PREFIX + k in f:
                f[HISTORY_PREFIX + k][sel] = v
        if time is not None and not self._time_set and "time" in f:
            f["time"][...] = time
            self._time_set = True
        f.flush()
        f["done"][sel] = 1
        f.flush()

    def _check_outputs(self, metrics: Mapping[str, np.ndarray]) -> None:
        names = tuple(metrics)
        if names != self._checked_names:  # read the file's names once per writer
            self.check_metric_names(list(names), "nothing of this chunk was written")
            self._checked_names = names

    def check_metric_names(self, names: list[str], done: str = "nothing was changed") -> None:
        """Refuse (one line) an engine whose metrics are not the file's (``metric_names``)."""
        stored = [str(m) for m in np.atleast_1d(self._f.attrs["metric_names"]) if m]
        if list(names) == stored:
            return
        new = [m for m in names if m not in stored]
        gone = [m for m in stored if m not in names]
        what = "; ".join(
            s for s in (f"new metrics {', '.join(new)}" if new else "",
                        f"metrics no longer computed {', '.join(gone)}" if gone else "",
                        "the same metrics in another order" if not (new or gone) else "")
            if s
        )  # fmt: skip
        raise ResultsFileError(
            f"{self._f.filename} was written by an engine with other outputs ({what}): {done}; "
            "resume it with the version of hafc-jax that started it, or start a new file "
            "(another -o, or --overwrite)"
        )

    def close(self) -> None:
        try:
            if self._f.id.valid:
                self._f.close()
        finally:
            if self._lock is not None:
                self._lock.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _take_lock(path: Path) -> WriterLock:
    try:
        return WriterLock(path).acquire()
    except LockedError as exc:
        raise ResultsFileError(str(exc)) from None
    except OSError as exc:
        raise ResultsFileError(f"cannot take the writer lock for {path}: {exc}") from None


def _superblock(path: Path):
    try:
        return read_superblock(path)
    except SuperblockError as exc:
        raise ResultsFileError(f"cannot read {path} as HDF5: {exc}") from None
    except OSError as exc:
        raise ResultsFileError(f"cannot read {path}: {exc.strerror or exc}") from None


def _truncated_message(path: Path, sb) -> str:
    return (
        f"{path} is truncated ({sb.file_size} bytes of the {sb.eof_address} its HDF5 header "
        "promises: a copy or a disk that was cut short)"
    )


def _open_for_writing(path: Path) -> h5py.File:
    try:
        return h5py.File(path, "r+", libver="latest")
    except OSError as exc:
        raise ResultsFileError(
            f"cannot open {path} for writing: {' '.join(str(exc).split())}"
        ) from None


_BUSY_RETRIES, _BUSY_WAIT_S = 50, 0.04  # up to 2 s for a writer entering SWMR mode


def _busy(exc: OSError) -> bool:
    """A writer is opening the file: HDF5's file lock, held until its switch to SWMR mode
    (EAGAIN; milliseconds, when a sweep resumes), or opened for writing after the superblock
    was read."""
    return exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK) or "already open for write" in str(exc)


def as_text(v):
    """An HDF5 attribute as Python text where it is bytes."""
    return v.decode() if isinstance(v, bytes) else v


def _open_for_reading(path: str | Path) -> h5py.File:
    """Open read-only, after checking the superblock: a file that is shorter than its header
    says is refused here (libhdf5's SWMR reader would retry its damaged metadata for minutes);
    a file a sweep is writing, or whose writer was killed, is read in SWMR mode; a writer that
    is opening the file is waited for (``_busy``), the superblock read again."""
    path = Path(path)
    for attempt in range(_BUSY_RETRIES + 1):
        sb = _superblock(path)
        if not sb.checksum_ok:
            raise ResultsFileError(f"{path} is damaged: its HDF5 superblock fails its checksum")
        if sb.truncated:
            raise ResultsFileError(_truncated_message(path, sb))
        try:
            if sb.open_for_writing:
                return h5py.File(path, "r", libver="latest", swmr=True)
            return h5py.File(path, "r")
        except OSError as exc:
            if _busy(exc) and attempt < _BUSY_RETRIES:
                time.sleep(_BUSY_WAIT_S)
                continue
            raise ResultsFileError(
                f"cannot read {path} as HDF5: {' '.join(str(exc).split())}"
            ) from None


def open_for_reading(path: str | Path) -> h5py.File:
    """A results file opened read-only the way every reader opens it (superblock checked
    first, SWMR for a file being written, a writer entering SWMR mode waited for)."""
    return _open_for_reading(path)


def read_attr(path: str | Path, name: str):
    """One root attribute of a results file (ResultsFileError if not a results file)."""
    with _open_for_reading(path) as f:
        if f.attrs.get("schema") != SCHEMA:
            raise ResultsFileError(f"{path} is not a hafc-jax sweep file")
        v = f.attrs.get(name)
    return as_text(v)


class Results:
    """Read access to a results file, returning NumPy arrays (use as a context manager)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            what = "is not a regular file" if self.path.exists() else "not found"
            raise ResultsFileError(f"results file {what}: {self.path}")
        self._f = _open_for_reading(self.path)
        try:
            if self._f.attrs.get("schema") != SCHEMA:
                raise ResultsFileError(f"{self.path} is not a hafc-jax sweep file")
            self.grid, self.shape, self.n = _verify(self._f, self.path)
        except BaseException:
            self._f.close()
            raise
        self.writer = _writer_state(self.path)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        self._f.close()

    def attrs(self) -> dict:
        """Every root attribute, bytes decoded."""
        return {k: as_text(v) for k, v in self._f.attrs.items()}

    def attr(self, name: str, default=None):
        return as_text(self._f.attrs.get(name, default))

    @property
    def axes(self) -> dict[str, np.ndarray]:
        """Grid axis name -> its values along its dimension (a per-axis group swept as one
        axis, ``gamma = [...]``, is named by its stem)."""
        return {
            a: _read(self._f, a if len(g["axes"]) > 1 else g["dim"], self.path)
            for g in self.grid
            for a in g["axes"]
        }

    @property
    def axis_names(self) -> list[str]:
        return [a for g in self.grid for a in g["axes"]]

    @property
    def metric_names(self) -> list[str]:
        return [str(m) for m in self._f.attrs["metric_names"] if m]

    @property
    def history_names(self) -> list[str]:
        return [str(h).removeprefix(HISTORY_PREFIX) for h in self._f.attrs["history_names"] if h]

    @property
    def done(self) -> np.ndarray:
        return _read(self._f, "done", self.path).astype(bool)

    @property
    def time(self) -> np.ndarray | None:
        return _read(self._f, "time", self.path) if "time" in self._f else None

    def param(self, name: str) -> np.ndarray:
        """A run parameter's column. A per-axis group's stem (``gamma``) reads its members where
        they are equal in every row (a ResultsFileError naming them where not); a member
        (``gamma_q``) of a file from before its group was per axis reads the one column."""
        key = PARAM_PREFIX + name
        members = AXIS_GROUPS.get(name, ())
        if key not in self._f and members and all(PARAM_PREFIX + m in self._f for m in members):
            cols = [_read(self._f, PARAM_PREFIX + m, self.path) for m in members]
            if not all(np.array_equal(cols[0], c, equal_nan=True) for c in cols[1:]):
                raise ResultsFileError(
                    f"{name} differs between the axes in {self.path}: name one of "
                    + ", ".join(members)
                )
            return cols[0]
        stem = GROUP_OF.get(name)
        if key not in self._f and stem and PARAM_PREFIX + stem in self._f:
            key = PARAM_PREFIX + stem
        return _read(self._f, key, self.path)

    def metric(self, name: str) -> np.ndarray:
        if name not in self._f or name not in self.metric_names:
            raise ResultsFileError(
                f"no metric '{name}' in {self.path}; available: {', '.join(self.metric_names)}"
            )
        return _read(self._f, name, self.path)

    def component_labels(self, name: str) -> list[str]:
        """Labels along a field's first trailing dimension (e.g. p, q, r)."""
        is_metric = name in self.metric_names
        ds = self._f[name] if is_metric else self._f[HISTORY_PREFIX + name]
        axis = 1 if is_metric else 2
        if ds.ndim <= axis:
            return []
        scale = ds.dims[axis][0]
        return [x.decode() if isinstance(x, bytes) else str(x) for x in scale[...]]

    def history(self, name: str, combos) -> np.ndarray:
        key = HISTORY_PREFIX + name
        if key not in self._f:
            raise ResultsFileError(
                f"no history '{name}' in {self.path}; available: "
                f"{', '.join(self.history_names) or 'none (metrics-only sweep)'}"
            )
        combos = np.asarray(combos, dtype=np.int64).ravel()
        if len(combos) == 0:
            return np.empty((0, *self._f[key].shape[1:]), self._f[key].dtype)
        if combos.min() < 0 or combos.max() >= self.n:
            raise ResultsFileError(f"combination numbers must be in 0..{self.n - 1}")
        uniq, inverse = np.unique(combos, return_inverse=True)  # h5py wants increasing indices
        return _read(self._f, key, self.path, uniq)[inverse]

    def values_at(self, combos) -> dict[str, np.ndarray]:
        return {a: self.param(a)[np.asarray(combos)] for a in self.axis_names}


# Root attributes a reader needs (docs/hdf5.md, "Root attributes").
REQUIRED_ATTRS = ("schema", "grid_json", "grid_dims", "grid_shape", "metric_names", "spec_hash")


def _read(f: h5py.File, name: str, path: Path, sel=Ellipsis) -> np.ndarray:
    """``f[name][sel]``, a damaged dataset (bad chunk, cut-off data) as one ResultsFileError."""
    try:
        return f[name][sel]
    except (OSError, KeyError, ValueError) as exc:
        raise ResultsFileError(
            f"{path} is damaged: dataset '{name}' cannot be read ({' '.join(str(exc).split())})"
        ) from None


def _columns(f: h5py.File, axis: str) -> tuple[str, ...]:
    """The param columns holding an axis: its own, or a per-axis group's three members."""
    members = AXIS_GROUPS.get(axis, ())
    if PARAM_PREFIX + axis in f or not any(PARAM_PREFIX + m in f for m in members):
        return (axis,)
    return members


def _damaged(path: Path, what: str) -> ResultsFileError:
    return ResultsFileError(
        f"{path} is damaged or incomplete: {what}; it cannot be read or resumed (run the sweep "
        "again with --overwrite)"
    )


def _verify(f: h5py.File, path: Path):
    """Check before reading: required attributes and datasets, sizes against the grid, and the
    done mask against the statuses. Returns (grid, shape, n); raises one ResultsFileError."""
    for a in REQUIRED_ATTRS:
        if a not in f.attrs:
            raise _damaged(path, f"root attribute '{a}' is missing")
    try:
        grid = json.loads(f.attrs["grid_json"])
        shape = tuple(int(g["size"]) for g in grid)
        axes = [(str(g["dim"]), [str(a) for a in g["axes"]]) for g in grid]
    except (TypeError, ValueError, KeyError) as exc:
        raise _damaged(path, f"attribute 'grid_json' is not a grid ({exc})") from None
    stored_shape = tuple(int(x) for x in np.atleast_1d(f.attrs["grid_shape"]))
    if stored_shape != shape:
        raise _damaged(path, f"grid_shape {stored_shape} disagrees with grid_json {shape}")
    n = int(np.prod(shape, dtype=np.int64))
    names = ["combination", "done"]
    for dim, ax in axes:
        # a per-axis group's axis (gamma) is stored as its members' columns (param_gamma_p, ...)
        names += [INDEX_PREFIX + dim] + [PARAM_PREFIX + m for a in ax for m in _columns(f, a)]
        names += [dim] if len(ax) == 1 else [dim, *ax]
    metric_names = [str(m) for m in np.atleast_1d(f.attrs["metric_names"]) if m]
    history_names = [str(h) for h in np.atleast_1d(f.attrs.get("history_names", [""])) if h]
    names += metric_names + history_names
    per_combination = set(names) - {dim for dim, _ in axes} - {a for _, ax in axes for a in ax}
    for name in names:
        if name not in f or not isinstance(f[name], h5py.Dataset):
            raise _damaged(path, f"dataset '{name}' is missing")
        if name in per_combination and (not f[name].shape or f[name].shape[0] != n):
            raise _damaged(path, f"dataset '{name}' has shape {f[name].shape}, not ({n}, ...)")
        if f[name].dtype.kind not in "biuf":  # every field of ours is numbers (no strings)
            raise _damaged(path, f"dataset '{name}' holds {f[name].dtype}, not numbers")
    done = _read(f, "done", path)
    if done.size and done.max() > 1:
        raise _damaged(path, "the done mask holds values other than 0 and 1")
    if "status" in f and "status" in metric_names:
        status = _read(f, "status", path)
        bad = np.flatnonzero((done == 1) & (status < 0))
        if len(bad):
            intact = int((done == 1).sum()) - len(bad)
            raise ResultsFileError(
                f"{path} is damaged: {len(bad)} rows are marked done but hold no result "
                f"(first: combination {bad[0]}); {intact} other done rows look intact; run the "
                "sweep again with --overwrite"
            )
    return grid, shape, n


def _writer_state(path: Path) -> str | None:
    """'running (pid ...)' while a sweep writes the file, 'interrupted ...' when its writer died
    with the file open, None for a closed file."""
    try:
        sb = read_superblock(path)
    except (SuperblockError, OSError):
        return None
    live = live_writer(path)
    if live is not None:
        return f"running ({live.describe()})"
    if sb.open_for_writing:
        held = read_holder(path)
        who = f" ({held.describe()})" if held else ""
        return (
            f"interrupted: its writer{who} died; `hafc sweep SPEC -o {path} --resume` finishes it"
        )
    return None
