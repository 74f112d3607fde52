"""The sweep driver: plain Python around one jitted ``simulate_batch`` call per chunk.

Chunks are the remaining (not done) combinations, ``batch_size`` at a time; the last is padded
so nothing retraces. Chunk k+1 is dispatched before chunk k is written, so on an accelerator
the HDF5 write overlaps the next chunk's computation (JAX dispatches asynchronously).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import parameters as names
from ..parameters import CONDITION_FIELDS
from . import budget
from .chunking import (
    auto_batch_size,
    default_max_batch,
    iter_chunks,
    memory_budget_bytes,
    pad_indices,
    tree_nbytes,
)
from .grid import Grid, expand
from .spec import SpecError, SweepSpec, check_against_config, spec_difference, spec_hash


@dataclass(frozen=True)
class SweepReport:
    path: Path
    n_total: int
    n_already_done: int
    n_run: int
    batch_size: int
    n_chunks: int
    seconds: float
    first_chunk_seconds: float  # includes compilation
    recovered: str | None = None  # the killed writer whose file a resume took over

    @property
    def combos_per_s(self) -> float:
        """Throughput after the first chunk (compile excluded); nan with a single chunk."""
        rest = self.n_run - min(self.n_run, self.batch_size)
        dt = self.seconds - self.first_chunk_seconds
        return rest / dt if rest > 0 and dt > 0 else float("nan")


def _fields(tree) -> dict[str, Any]:
    """NamedTuple (or mapping) -> {field: leaf}, so new Metrics/History fields need no code."""
    if hasattr(tree, "_asdict"):
        return dict(tree._asdict())
    return dict(tree)


def config_to_json(config) -> str:
    if hasattr(config, "model_dump_json"):
        return config.model_dump_json()
    return json.dumps(config, sort_keys=True, default=str)


def batched_params(grid: Grid, base_params, combos: np.ndarray):
    """RunParams for the combinations ``combos``: swept fields from the grid, the others
    broadcast from ``base_params``; dtypes are the base's."""
    values = grid.values_at(combos)
    out = {}
    for name, leaf in _fields(base_params).items():
        dtype = np.asarray(leaf).dtype
        swept = name if name in values else names.GROUP_OF.get(name)  # kp_q from axis kp
        if swept in values:
            out[name] = values[swept].astype(dtype)
        else:
            out[name] = np.full(len(combos), np.asarray(leaf), dtype=dtype)
    return type(base_params)(**out)


def _check_axes(grid: Grid, base_params) -> None:
    known = tuple(_fields(base_params))
    for a in grid.axis_names:
        if a not in known and not set(names.AXIS_GROUPS.get(a, ("",))) <= set(known):
            raise SpecError(f"grid axis '{a}' is not a run parameter ({', '.join(known)})")


def run_sweep(
    spec: SweepSpec,
    out_path: str | Path,
    *,
    config,
    base_params,
    simulate_batch: Callable,
    batch_size: int | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    budget_bytes: int | None = None,
    extra_attrs: dict[str, str] | None = None,
    prepare: Callable[[], object] | None = None,
    memory_cap: int | str | None = None,
    file_cap: int | str | None = None,
) -> SweepReport:
    """Run every not-yet-done combination of ``spec``'s grid and stream it into ``out_path``.

    ``simulate_batch(config, params)`` -> Trajectory(metrics, history) with a leading batch
    axis on every leaf (docs/design.md); it should be jitted, as it is called once per chunk.
    ``resume=True`` continues an existing file made by the same spec and config (or starts a
    new one if there is none); otherwise an existing file needs ``overwrite=True``.
    ``prepare()``, if given, runs once before anything is traced or simulated (and not at all
    when a resumed file is already complete).
    ``memory_cap``/``file_cap`` (bytes or sizes such as "2GiB"; defaults in
    :mod:`hafc_jax.sweep.budget`) bound the grid's bookkeeping, one run's history and one
    chunk, and the results file; they and the output path are checked before ``prepare()``,
    before anything is traced, and before the file is created. A batch larger than the grid is
    clamped to it.
    """
    from hafc_jax.io import SweepWriter

    out_path = Path(out_path)
    grid = expand(spec)
    cap = budget.memory_cap(memory_cap)
    budget.check_grid_size(grid.shape, cap)  # before anything of size N exists
    budget.check_writable(out_path)
    _check_axes(grid, base_params)
    check_against_config(spec, config)
    budget.check_simulation(config, cap)  # one run's history, from the horizon alone
    if batch_size is not None:
        if batch_size < 1:
            raise SpecError(f"batch size must be >= 1, got {batch_size}")
        batch_size = min(int(batch_size), grid.size)  # never pad beyond the grid
    config_json = config_to_json(config)
    digest = spec_hash(spec, config_json)
    stride = spec.output.history_stride

    if resume and out_path.exists():
        writer = SweepWriter.resume(
            out_path, digest, lambda a: spec_difference(spec, config_json, a)
        )  # refuses a different spec, untouched
        try:
            given = batch_size is not None
            batch_size = batch_size or int(np.asarray(_stored_batch(out_path)))
            batch_size = min(batch_size, grid.size)
            per_run = (budget.run_history_bytes(config) or 0) + budget.METRIC_BYTES_PER_RUN
            budget.check_chunk(per_run, batch_size, cap, given=given)
            if prepare is not None and not writer.done.all():
                prepare()
        except BaseException:
            writer.close()
            raise
    else:
        if prepare is not None:
            prepare()
        batch_size, layout, attrs = plan_file(
            spec,
            grid,
            config=config,
            base_params=base_params,
            simulate_batch=simulate_batch,
            batch_size=batch_size,
            budget_bytes=budget_bytes,
            cap=cap,
            digest=digest,
            config_json=config_json,
            out_path=out_path,
            file_cap=file_cap,
            extra_attrs=extra_attrs,
        )
        writer = SweepWriter.create(
            out_path, layout, attrs, batch_size=batch_size, overwrite=overwrite or resume
        )
    if batch_size < 1:
        raise SpecError(f"batch size must be >= 1, got {batch_size}")

    try:
        done = writer.done
        n_done0 = int(done.sum())
        todo = np.flatnonzero(done == 0)
        del done
        report = _drive(
            grid,
            writer,
            todo,
            n_done0,
            out_path,
            config,
            base_params,
            simulate_batch,
            batch_size,
            stride,
            spec.output.histories,
            progress,
        )
    finally:
        writer.close()
    if writer.recovered is not None:
        who = writer.recovered
        report = replace(report, recovered=who if isinstance(who, str) else who.describe())
    return report


def plan_file(
    spec: SweepSpec,
    grid: Grid,
    *,
    config,
    base_params,
    simulate_batch: Callable,
    batch_size: int | None,
    budget_bytes: int | None,
    cap: int,
    digest: str,
    config_json: str,
    out_path: Path,
    file_cap: int | str | None,
    extra_attrs: dict[str, str] | None = None,
):
    """(batch_size, layout, attrs) of a new results file: the shape probe (a trace), the batch
    size (given, else from the memory budget), the chunk and file checks, and the root
    attributes. Shared by run_sweep and the cluster driver (hafc_jax.sweep.cluster), so both
    write the same file."""
    import jax

    from hafc_jax.io import make_layout, provenance

    stride = spec.output.history_stride
    # Probe at the batch size most likely to run (the given one, or the grid up to the
    # cap): JAX keeps the trace, so the first real chunk of that size is not traced again.
    b0 = batch_size or min(grid.size, default_max_batch())
    one = batched_params(grid, base_params, np.zeros(b0, dtype=np.int64))
    # Shapes only (a trace, no compile). simulate_batch must not cache values computed
    # during its first trace (closed_loop_backend builds the plant eagerly beforehand;
    # jax.ensure_compile_time_eval() would make this safe for any function, at ~6x the
    # tracing time on the closed loop).
    # The flight condition (eas_kt, altitude_ft, damage_case) decides the trim on the host:
    # the probe takes the base config's (trimmed by prepare(); shapes do not depend on it),
    # concrete, and everything else traced for its shape.
    base = _fields(base_params)
    fixed = {
        k: np.full(np.shape(v), np.asarray(base[k]), np.asarray(v).dtype)
        for k, v in _fields(one).items()
        if k in CONDITION_FIELDS and k in base
    }

    def probe(p):
        return simulate_batch(config, p._replace(**fixed) if fixed else p)

    shapes = jax.eval_shape(probe, one)
    per_run = tree_nbytes(shapes) // b0
    given = batch_size is not None
    if batch_size is None:
        budget_bytes = min(budget_bytes or memory_budget_bytes(), cap)
        batch_size = auto_batch_size(per_run, grid.size, budget_bytes)  # memory estimate
    budget.check_chunk(per_run, batch_size, cap, given=given)
    metric_shapes = {k: (v.shape[1:], v.dtype) for k, v in _fields(shapes.metrics).items()}
    history_shapes = None
    if spec.output.histories:
        history_shapes = {}
        for k, v in _fields(shapes.history).items():
            s = v.shape[1:]
            if s:
                s = (len(range(0, s[0], stride)), *s[1:])
            history_shapes[k] = (s, v.dtype)
    layout = make_layout(
        grid_dims=[(d.name, d.axes, d.size) for d in grid.dims],
        grid_values=grid.values,
        param_dtypes={k: np.asarray(v).dtype for k, v in _fields(base_params).items()},
        metric_shapes=metric_shapes,
        history_shapes=history_shapes,
    )
    stored = sum(
        int(np.prod(fl.shape, dtype=np.int64)) * np.dtype(fl.dtype).itemsize
        for fl in (*layout.params, *layout.metrics, *layout.history)
    )
    budget.check_file(grid.size, stored, budget.file_cap(out_path, file_cap), out_path)
    attrs = {
        "name": spec.name,
        "description": spec.description,
        "spec_toml": spec.source_toml,
        "spec_json": spec.model_dump_json(),
        "spec_hash": digest,
        "config_json": config_json,
        "batch_size": int(batch_size),
        "history_stride": int(stride),
        **provenance(),
        **_gradient_attrs(spec),
        **(extra_attrs or {}),
    }
    return batch_size, layout, attrs


def _gradient_attrs(spec: SweepSpec) -> dict[str, str]:
    if not spec.output.gradients:
        return {}
    from .gradients import attrs_of

    return attrs_of(spec)


def chunk_rows(grid: Grid, base_params, chunk: np.ndarray, result, stride: int, histories: bool):
    """What ``SweepWriter.write_chunk`` takes for the combinations ``chunk`` from one padded
    batch's ``result``: (params, metrics, history, grid index, time), as NumPy arrays."""
    import jax

    result = jax.device_get(result)
    n = len(chunk)
    metrics = {k: np.asarray(v)[:n] for k, v in _fields(result.metrics).items()}
    history = None
    t = None
    if histories:
        hist = {k: np.asarray(v)[:n] for k, v in _fields(result.history).items()}
        hist = {k: (v[:, ::stride] if v.ndim > 1 else v) for k, v in hist.items()}
        t = hist.pop("t", None)
        t = None if t is None else t[0]
        history = hist
    params = {
        k: np.asarray(v)[:n] for k, v in _fields(batched_params(grid, base_params, chunk)).items()
    }
    index = dict(zip((d.name for d in grid.dims), grid.unravel(chunk), strict=True))
    return params, metrics, history, index, t


def _stored_batch(path: Path):
    from hafc_jax.io import read_attr

    return read_attr(path, "batch_size")


def _drive(
    grid,
    writer,
    todo,
    n_done0,
    out_path,
    config,
    base_params,
    simulate_batch,
    batch_size,
    stride,
    histories,
    progress,
) -> SweepReport:
    from tqdm import tqdm

    t0 = time.perf_counter()
    first_dt = 0.0
    n_chunks = 0
    bar = tqdm(
        total=grid.size,
        initial=n_done0,
        unit="combo",
        desc=out_path.name,
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
    )

    def write(chunk, result):
        nonlocal first_dt, n_chunks
        rows = chunk_rows(grid, base_params, chunk, result, stride, histories)
        writer.write_chunk(chunk, *rows)
        n = len(chunk)
        n_chunks += 1
        if n_chunks == 1:
            first_dt = time.perf_counter() - t0
        bar.update(n)

    pending = None
    try:
        for chunk in iter_chunks(todo, batch_size):
            params = batched_params(grid, base_params, pad_indices(chunk, batch_size))
            try:
                result = simulate_batch(config, params)
            except BaseException:
                if pending is not None:  # keep the finished chunk before giving up
                    write(*pending)
                raise
            if pending is not None:
                write(*pending)
            pending = (chunk, result)
        if pending is not None:
            write(*pending)
    finally:
        bar.close()
    return SweepReport(
        path=out_path,
        n_total=grid.size,
        n_already_done=n_done0,
        n_run=len(todo),
        batch_size=batch_size,
        n_chunks=n_chunks,
        seconds=time.perf_counter() - t0,
        first_chunk_seconds=first_dt,
    )
