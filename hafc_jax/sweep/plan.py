"""One sweep plan for both executors (the local runner, ``runner.run_sweep``, and the Dask
driver, ``cluster.run_cluster_sweep``): the grid, the caps, the batch size, the results file's
layout and attributes, and the resume checks, decided once here so that both write the same
file and refuse the same input with the same line (docs/design.md, "The sweep").

- :class:`Engine`: what computes the rows (the config, its base run parameters, the batched
  simulation, the set-up to run before anything is traced);
- :class:`Options`: what the user chose (batch size, resume or overwrite, progress, caps);
- :func:`make_plan`: every check that needs neither the closed loop nor the file, in the order
  the user meets them (the grid's size against the memory cap before anything of its size
  exists, the output path, the axes, the config, one run's history, the batch size);
- :func:`open_results`: the results file created (the shape probe, the batch size from the
  memory budget, the chunk and file checks) or resumed (same spec and config, else untouched);
- :func:`ready`: before the first row of a resumed file runs, the set-up and the chunk check
  (and, for the cluster's shards, the layout).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..parameters import CONDITION_FIELDS
from . import budget
from .chunking import auto_batch_size, default_max_batch, memory_budget_bytes, tree_nbytes
from .grid import Grid, expand
from .rows import batched_params, check_axes, fields
from .spec import SpecError, SweepSpec, check_against_config, spec_difference, spec_hash


@dataclass(frozen=True)
class Engine:
    """What computes a sweep's rows. ``simulate_batch(config, params)`` -> Trajectory(metrics,
    history) with a leading batch axis on every leaf (docs/design.md); it should be jitted, as
    it is called once per chunk. ``prepare()``, if given, runs once before anything is traced or
    simulated (and not at all when a resumed file is already complete). ``metric_names``, if
    given, are checked against a resumed file's before anything runs."""

    config: Any
    base_params: Any
    simulate_batch: Callable
    prepare: Callable[[], object] | None = None
    # the metrics' names where known without a run (the closed loop's Metrics fields): a
    # resumed file of other metrics is then refused before anything is computed
    metric_names: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Options:
    """What the user chose. ``resume``: continue an existing file made by the same spec and
    config (or start one if there is none); otherwise an existing file needs ``overwrite``.
    ``memory_cap``/``file_cap``: bytes or sizes such as "2GiB" (defaults in
    :mod:`hafc_jax.sweep.budget`). A batch larger than the grid is clamped to it."""

    batch_size: int | None = None
    resume: bool = False
    overwrite: bool = False
    progress: bool = True
    budget_bytes: int | None = None
    memory_cap: int | str | None = None
    file_cap: int | str | None = None
    extra_attrs: Mapping[str, str] = field(default_factory=dict)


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


@dataclass(frozen=True)
class Plan:
    """A checked sweep: the spec's grid, the memory cap, the config's JSON and the digest that
    ties a results file to both; ``batch_size`` is the given one clamped to the grid (None: from
    the memory budget when the file is made, or the file's own on a resume)."""

    spec: SweepSpec
    out_path: Path
    engine: Engine
    options: Options
    grid: Grid
    cap: int
    config_json: str
    digest: str
    batch_size: int | None

    @property
    def stride(self) -> int:
        return self.spec.output.history_stride

    @property
    def histories(self) -> bool:
        return bool(self.spec.output.histories)

    @property
    def resuming(self) -> bool:
        return self.options.resume and self.out_path.exists()


@dataclass(frozen=True)
class Opened:
    """The results file as an executor holds it: its writer, the batch size its chunks have, and
    (made now, or by :func:`ready`) the layout and attributes a shard of it takes."""

    writer: Any  # hafc_jax.io.SweepWriter
    batch_size: int
    layout: Any = None
    attrs: dict | None = None


def config_to_json(config) -> str:
    if hasattr(config, "model_dump_json"):
        return config.model_dump_json()
    return json.dumps(config, sort_keys=True, default=str)


def check_batch_size(batch_size: int | None, n: int) -> int | None:
    """A given batch size >= 1, clamped to the grid's ``n`` (never pad beyond the grid)."""
    if batch_size is None:
        return None
    if batch_size < 1:
        raise SpecError(f"batch size must be >= 1, got {batch_size}")
    return min(int(batch_size), n)


def make_plan(spec: SweepSpec, out_path: str | Path, engine: Engine, options: Options) -> Plan:
    """The checks every sweep passes before its closed loop is built or its file touched."""
    out_path = Path(out_path)
    grid = expand(spec)
    cap = budget.memory_cap(options.memory_cap)
    budget.check_grid_size(grid.shape, cap)  # before anything of size N exists
    budget.check_writable(out_path)
    check_axes(grid, engine.base_params)
    check_against_config(spec, engine.config)
    budget.check_simulation(engine.config, cap)  # one run's history, from the horizon alone
    config_json = config_to_json(engine.config)
    return Plan(
        spec=spec,
        out_path=out_path,
        engine=engine,
        options=options,
        grid=grid,
        cap=cap,
        config_json=config_json,
        digest=spec_hash(spec, config_json),
        batch_size=check_batch_size(options.batch_size, grid.size),
    )


def open_results(plan: Plan) -> Opened:
    """Resume the results file (a different spec or config is refused, the file untouched) or
    create it: the set-up, the shape probe and the file's checks first (:func:`file_layout`)."""
    from hafc_jax.io import SweepWriter, read_attr

    if plan.resuming:
        writer = SweepWriter.resume(
            plan.out_path, plan.digest, lambda a: spec_difference(plan.spec, plan.config_json, a)
        )
        try:
            if plan.engine.metric_names is not None:
                writer.check_metric_names(list(plan.engine.metric_names))
            stored = int(np.asarray(read_attr(plan.out_path, "batch_size")))
            batch_size = min(plan.batch_size or stored, plan.grid.size)
            if batch_size < 1:
                raise SpecError(f"batch size must be >= 1, got {batch_size}")
        except BaseException:
            writer.close()
            raise
        return Opened(writer, batch_size)
    if plan.engine.prepare is not None:
        plan.engine.prepare()
    batch_size, layout, attrs = file_layout(plan)
    writer = SweepWriter.create(
        plan.out_path,
        layout,
        attrs,
        batch_size=batch_size,
        overwrite=plan.options.overwrite or plan.options.resume,
    )
    return Opened(writer, batch_size, layout, attrs)


def remaining(writer) -> tuple[int, np.ndarray]:
    """(rows done, the combinations still to run, sorted) of an open results file."""
    done = writer.done
    return int(done.sum()), np.flatnonzero(done == 0)


def ready(plan: Plan, opened: Opened, *, layout: bool = False) -> Opened:
    """Before the first row of a resumed file runs: the chunk check against the memory cap, the
    set-up and, with ``layout``, the file's layout for its shards (a shape probe). A file made
    now has been through all of it."""
    if opened.layout is not None:
        return opened
    per_run = (budget.run_history_bytes(plan.engine.config) or 0) + budget.METRIC_BYTES_PER_RUN
    budget.check_chunk(per_run, opened.batch_size, plan.cap, given=plan.batch_size is not None)
    if plan.engine.prepare is not None:
        plan.engine.prepare()
    if not layout:
        return opened
    _, shard_layout, attrs = file_layout(plan, opened.batch_size, file_cap=2**62)  # transient
    return replace(opened, layout=shard_layout, attrs=attrs)


def _probe_shapes(plan: Plan, b0: int):
    """The shapes of one batch of ``b0`` rows' result (a trace, no compile). Probed at the
    batch size most likely to run (the given one, or the grid up to the cap): JAX keeps the
    trace, so the first real chunk of that size is not traced again. ``simulate_batch`` must not
    cache values computed during its first trace (closed_loop_backend builds the plant eagerly
    beforehand; jax.ensure_compile_time_eval() would make this safe for any function, at ~6x the
    tracing time on the closed loop). The flight condition (eas_kt, altitude_ft, damage_case)
    decides the trim on the host: the probe takes the base config's (trimmed by prepare();
    shapes do not depend on it), concrete, and everything else traced for its shape."""
    import jax

    engine = plan.engine
    one = batched_params(plan.grid, engine.base_params, np.zeros(b0, dtype=np.int64))
    base = fields(engine.base_params)
    fixed = {
        k: np.full(np.shape(v), np.asarray(base[k]), np.asarray(v).dtype)
        for k, v in fields(one).items()
        if k in CONDITION_FIELDS and k in base
    }

    def probe(p):
        return engine.simulate_batch(engine.config, p._replace(**fixed) if fixed else p)

    return jax.eval_shape(probe, one)


def _layout_of(plan: Plan, shapes):
    """The results file's layout from one batch's result shapes (histories sampled every
    ``history_stride`` steps, when kept)."""
    from hafc_jax.io import make_layout

    metric_shapes = {k: (v.shape[1:], v.dtype) for k, v in fields(shapes.metrics).items()}
    history_shapes = None
    if plan.histories:
        history_shapes = {}
        for k, v in fields(shapes.history).items():
            s = v.shape[1:]
            if s:
                s = (len(range(0, s[0], plan.stride)), *s[1:])
            history_shapes[k] = (s, v.dtype)
    grid = plan.grid
    return make_layout(
        grid_dims=[(d.name, d.axes, d.size) for d in grid.dims],
        grid_values=grid.values,
        param_dtypes={k: np.asarray(v).dtype for k, v in fields(plan.engine.base_params).items()},
        metric_shapes=metric_shapes,
        history_shapes=history_shapes,
    )


def _attrs(plan: Plan, batch_size: int) -> dict:
    from hafc_jax.io import provenance

    spec = plan.spec
    return {
        "name": spec.name,
        "description": spec.description,
        "spec_toml": spec.source_toml,
        "spec_json": spec.model_dump_json(),
        "spec_hash": plan.digest,
        "config_json": plan.config_json,
        "batch_size": int(batch_size),
        "history_stride": int(plan.stride),
        **provenance(),
        **_gradient_attrs(spec),
        **plan.options.extra_attrs,
    }


def file_layout(plan: Plan, batch_size: int | None = None, file_cap: int | str | None = None):
    """(batch_size, layout, attrs) of a new results file: the shape probe (a trace), the batch
    size (given, else from the memory budget), the chunk and file checks, and the root
    attributes. Both executors write this file."""
    batch_size = batch_size or plan.batch_size
    given = batch_size is not None
    b0 = batch_size or min(plan.grid.size, default_max_batch())
    shapes = _probe_shapes(plan, b0)
    per_run = tree_nbytes(shapes) // b0
    if batch_size is None:
        budget_bytes = min(plan.options.budget_bytes or memory_budget_bytes(), plan.cap)
        batch_size = auto_batch_size(per_run, plan.grid.size, budget_bytes)  # memory estimate
    budget.check_chunk(per_run, batch_size, plan.cap, given=given)
    layout = _layout_of(plan, shapes)
    stored = sum(
        int(np.prod(fl.shape, dtype=np.int64)) * np.dtype(fl.dtype).itemsize
        for fl in (*layout.params, *layout.metrics, *layout.history)
    )
    cap = budget.file_cap(plan.out_path, plan.options.file_cap if file_cap is None else file_cap)
    budget.check_file(plan.grid.size, stored, cap, plan.out_path)
    return batch_size, layout, _attrs(plan, batch_size)


def _gradient_attrs(spec: SweepSpec) -> dict[str, str]:
    if not spec.output.gradients:
        return {}
    from .gradients import attrs_of

    return attrs_of(spec)


def recovered(writer) -> str | None:
    """The killed writer whose file a resume took over, in words (None: none)."""
    who = writer.recovered
    if who is None:
        return None
    return who if isinstance(who, str) else who.describe()
