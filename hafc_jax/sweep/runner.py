"""The local executor: plain Python around one jitted ``simulate_batch`` call per chunk.

Chunks are the remaining (not done) combinations, ``batch_size`` at a time; the last is padded
so nothing retraces. Chunk k+1 is dispatched before chunk k is written, so on an accelerator
the HDF5 write overlaps the next chunk's computation (JAX dispatches asynchronously). The plan
(checks, batch size, file, resume) is :mod:`hafc_jax.sweep.plan`'s, shared with the Dask driver.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .chunking import iter_chunks, pad_indices
from .plan import Engine, Options, Plan, SweepReport, make_plan, open_results, ready, recovered
from .plan import remaining as remaining_rows
from .rows import batched_params, chunk_rows
from .spec import SweepSpec


def run_sweep(
    spec: SweepSpec, out_path: str | Path, engine: Engine, options: Options | None = None
) -> SweepReport:
    """Run every not-yet-done combination of ``spec``'s grid and stream it into ``out_path``.

    ``engine``: the config, its base run parameters, the batched simulation and its set-up
    (:class:`~hafc_jax.sweep.plan.Engine`); ``options``: batch size, resume or overwrite,
    progress, the memory and file caps (:class:`~hafc_jax.sweep.plan.Options`). The caps and the
    output path are checked before ``engine.prepare()``, before anything is traced, and before
    the file is created.
    """
    plan = make_plan(spec, out_path, engine, options or Options())
    opened = open_results(plan)
    try:
        n_done0, todo = remaining_rows(opened.writer)
        if len(todo):
            opened = ready(plan, opened)
        report = _drive(plan, opened, todo, n_done0)
    finally:
        opened.writer.close()
    return replace(report, recovered=recovered(opened.writer))


def progress_bar(plan: Plan, n_done0: int):
    """One tqdm bar over the grid's combinations, on stderr (off without ``progress``)."""
    from tqdm import tqdm

    return tqdm(
        total=plan.grid.size,
        initial=n_done0,
        unit="combo",
        desc=plan.out_path.name,
        disable=not plan.options.progress,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
    )


def _drive(plan: Plan, opened, todo: np.ndarray, n_done0: int) -> SweepReport:
    engine, writer, batch_size = plan.engine, opened.writer, opened.batch_size
    t0 = time.perf_counter()
    first_dt = 0.0
    n_chunks = 0
    bar = progress_bar(plan, n_done0)

    def write(chunk, result):
        nonlocal first_dt, n_chunks
        rows = chunk_rows(plan.grid, engine.base_params, chunk, result, plan.stride, plan.histories)
        writer.write_chunk(chunk, *rows)
        n_chunks += 1
        if n_chunks == 1:
            first_dt = time.perf_counter() - t0
        bar.update(len(chunk))

    pending = None
    try:
        for chunk in iter_chunks(todo, batch_size):
            params = batched_params(plan.grid, engine.base_params, pad_indices(chunk, batch_size))
            try:
                result = engine.simulate_batch(engine.config, params)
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
        path=plan.out_path,
        n_total=plan.grid.size,
        n_already_done=n_done0,
        n_run=len(todo),
        batch_size=batch_size,
        n_chunks=n_chunks,
        seconds=time.perf_counter() - t0,
        first_chunk_seconds=first_dt,
    )
