"""Batch size from a memory estimate (and, for large grids, a short timed calibration), and the
split of the remaining work into chunks.

The batch of a chunk is split over the local devices in equal blocks (``closed_loop._devices``),
so every size chosen here is a multiple of the block count (lcm(devices, 2)); a size given by
the user (``--batch-size``) is taken as is (``simulate_batch`` pads it with copies that are
dropped).
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np

# One run's outputs are held several times over while a chunk is in flight: the scan's stacked
# outputs on the device, their host copy, and the previous chunk's copy being written (the
# runner dispatches chunk k+1 before writing chunk k). Intermediates of one step are small
# next to the stacked history.
SAFETY_FACTOR = 4
MAX_BATCH = 4096
# On CPU a wider vmap buys little once the cores' vector units are busy, and progress is
# reported between chunks, so chunks stay short there.
MAX_BATCH_CPU = 256
MAX_BUDGET_BYTES = 2 * 1024**3


def tree_nbytes(tree) -> int:
    """Bytes of a pytree of arrays or ShapeDtypeStructs."""
    import jax

    return int(
        sum(
            np.prod(x.shape, dtype=np.int64) * np.dtype(x.dtype).itemsize
            for x in jax.tree_util.tree_leaves(tree)
        )
    )


def memory_budget_bytes() -> int:
    """A quarter of the accelerator's memory (or of available host RAM), at most 2 GiB."""
    import jax

    budget = None
    try:
        dev = jax.devices()[0]
        if dev.platform != "cpu":
            stats = dev.memory_stats() or {}
            if "bytes_limit" in stats:
                budget = int(stats["bytes_limit"]) // 4
    except Exception:  # memory stats are optional in JAX's API
        budget = None
    if budget is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
            budget = int(avail) // 4
        except (ValueError, OSError, AttributeError):
            budget = 512 * 1024**2
    return max(64 * 1024**2, min(budget, MAX_BUDGET_BYTES))


def n_batch_devices() -> int:
    """How many devices a chunk is split over (``closed_loop._devices.batch_devices``)."""
    from hafc_jax.closed_loop._devices import batch_devices

    return len(batch_devices())


def default_max_batch() -> int:
    """MAX_BATCH on an accelerator; on CPU MAX_BATCH_CPU per device (a host device is a core)."""
    import jax

    if jax.default_backend() == "cpu":
        return MAX_BATCH_CPU * n_batch_devices()
    return MAX_BATCH


def auto_batch_size(
    bytes_per_run: int,
    n_combinations: int,
    budget_bytes: int | None = None,
    max_batch: int | None = None,
) -> int:
    """Largest batch whose outputs (times SAFETY_FACTOR) fit the budget, within [1, max_batch]
    (MAX_BATCH on an accelerator, MAX_BATCH_CPU on CPU), and never more than the grid (a small
    grid runs as one chunk with no padding)."""
    budget = memory_budget_bytes() if budget_bytes is None else budget_bytes
    max_batch = default_max_batch() if max_batch is None else max_batch
    per = max(1, bytes_per_run) * SAFETY_FACTOR
    batch = max(1, min(max_batch, budget // per))
    if n_combinations <= batch:  # one chunk, no padding
        return int(max(1, n_combinations))
    return device_multiple(int(batch))


def batch_multiple(n_devices: int | None = None) -> int:
    """What every chosen batch is a multiple of: the number of equal blocks a batch is
    computed as (``closed_loop._devices.batch_blocks``: lcm(devices, 2)), so that no chunk
    is padded."""
    from hafc_jax.closed_loop._devices import batch_blocks

    return batch_blocks(n_batch_devices() if n_devices is None else n_devices)


def device_multiple(batch: int, n_devices: int | None = None) -> int:
    """``batch`` rounded down to a multiple of ``batch_multiple``; one smaller is kept (the
    memory estimate's, padded inside ``simulate_batch``)."""
    m = batch_multiple(n_devices)
    return int(batch - batch % m if batch >= m else batch)


def iter_chunks(todo: np.ndarray, batch_size: int) -> Iterator[np.ndarray]:
    """Consecutive slices of ``todo`` (sorted combination numbers), ``batch_size`` at a time."""
    for start in range(0, len(todo), batch_size):
        yield todo[start : start + batch_size]


def pad_indices(chunk: np.ndarray, batch_size: int) -> np.ndarray:
    """Pad a short (last) chunk to ``batch_size`` by repeating its last entry, so every call
    sees the same shapes and nothing is retraced; the padded rows are discarded."""
    if len(chunk) == batch_size:
        return chunk
    return np.concatenate([chunk, np.full(batch_size - len(chunk), chunk[-1], chunk.dtype)])


# ----------------------------------------------------------------------------- calibration
# A large grid's chunk size is timed rather than guessed: the cost per run-step of a batch
# depends on the structure (the direct law alone is fastest near 256 runs on this project's
# 2-core CPU, the hybrid RLS law near 1024: docs/benchmarks.md), and on the devices.
CALIBRATION_ENV = "HAFC_JAX_CALIBRATE"  # 0: no calibration (the memory estimate alone)
CALIBRATION_STEPS = 50  # steps of each timed run (the horizon shortened, the rest as is)
CALIBRATION_REPEATS = 2  # timed runs per candidate after the compile; the fastest counts
# Per device: on CPU around the old fixed cap and 4x it; on an accelerator wider.
CANDIDATES_PER_DEVICE_CPU = (128, 512)
CANDIDATES_PER_DEVICE_ACCELERATOR = (1024, 4096)
# Calibrate only grids worth it: at least this many chunks of the largest candidate, and this
# much work (run-steps; 2e7 is about 3 minutes at 1e5 run-steps/s, next to a calibration of
# two compiles, about 20 s on the GTM, or less from the persistent compilation cache).
CALIBRATION_MIN_CHUNKS = 4
CALIBRATION_MIN_RUN_STEPS = 2 * 10**7

_calibrated: dict[tuple, dict] = {}  # (structure, devices, candidates) -> the calibration


def calibration_enabled() -> bool:
    return os.environ.get(CALIBRATION_ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def batch_candidates(ceiling: int, n_devices: int, accelerator: bool) -> list[int]:
    """The batch sizes a calibration times: per-device sizes times the device count, within
    ``ceiling`` (the memory estimate's batch); none fits: the ceiling's device multiple."""
    per = CANDIDATES_PER_DEVICE_ACCELERATOR if accelerator else CANDIDATES_PER_DEVICE_CPU
    out = sorted({b * n_devices for b in per if b * n_devices <= ceiling})
    return out or [device_multiple(ceiling, n_devices)]


def pick_batch_size(time_batch, candidates, steps: int) -> dict:
    """Time every candidate with ``time_batch(b) -> seconds`` for ``b`` runs of ``steps`` steps;
    {"batch_size": the best run-steps/s, "run_steps_per_s": {b: rate}}."""
    rates = {int(b): b * steps / max(time_batch(b), 1e-12) for b in candidates}
    best = max(rates, key=lambda b: (rates[b], -b))
    return {"batch_size": best, "run_steps_per_s": rates}


def _closed_loop_timer(config, base_params):
    """(time_batch, steps, key) on ``config``'s structure with its horizon cut to about
    CALIBRATION_STEPS steps (whole history blocks); every run the base run."""
    import dataclasses
    import time

    import jax

    from hafc_jax.closed_loop import inputs, structure
    from hafc_jax.closed_loop._devices import batch_devices, run_blocks
    from hafc_jax.closed_loop._simulate import compiled_batch

    s = structure(config)
    blocks = max(1, round(CALIBRATION_STEPS / s.save_every))
    steps = min(s.n_steps, blocks * s.save_every)
    short = dataclasses.replace(s, n_steps=steps)
    devices = batch_devices()

    def time_batch(b: int) -> float:
        leaves = {
            k: np.full(b, np.asarray(v), np.asarray(v).dtype)
            for k, v in base_params._asdict().items()
        }
        p = type(base_params)(**leaves)
        tables, vectors, cn = inputs(config, p)
        fn = compiled_batch(short, devices)

        def run():  # simulate_batch's path: the blocks, one per device a call
            return jax.block_until_ready(run_blocks(fn, len(devices), (tables, vectors), (p, cn)))

        run()  # the compile and first touch
        best = float("inf")
        for _ in range(CALIBRATION_REPEATS):
            t0 = time.perf_counter()
            run()
            best = min(best, time.perf_counter() - t0)
        return best

    return time_batch, steps, (short, devices)


def choose_batch_size(
    bytes_per_run: int,
    n_combinations: int,
    budget_bytes: int | None = None,
    *,
    config=None,
    base_params=None,
    simulate_batch=None,
) -> int:
    """The batch of a new sweep: ``auto_batch_size`` (the memory estimate), or for a large grid
    of the closed loop (``simulate_batch`` is ``hafc_jax.closed_loop.simulate_batch``) the
    fastest of ``batch_candidates`` within the memory estimate, timed on the sweep's own
    structure (``_closed_loop_timer``), once per structure and device set in a process.
    ``HAFC_JAX_CALIBRATE=0`` turns the calibration off; a given ``--batch-size`` skips it."""
    import time

    import jax

    fallback = auto_batch_size(bytes_per_run, n_combinations, budget_bytes)
    if simulate_batch is None or config is None or base_params is None:
        return fallback
    if not calibration_enabled():
        return fallback
    from hafc_jax import closed_loop

    if simulate_batch is not closed_loop.simulate_batch:
        return fallback
    accelerator = jax.default_backend() != "cpu"
    n_dev = n_batch_devices()
    ceiling = auto_batch_size(bytes_per_run, n_combinations, budget_bytes, max_batch=MAX_BATCH)
    candidates = batch_candidates(ceiling, n_dev, accelerator)
    if len(candidates) < 2:
        return fallback
    if n_combinations < CALIBRATION_MIN_CHUNKS * candidates[-1]:
        return fallback
    if n_combinations * config.n_steps < CALIBRATION_MIN_RUN_STEPS:
        return fallback
    time_batch, steps, key = _closed_loop_timer(config, base_params)
    key = (*key, tuple(candidates))
    if key not in _calibrated:
        t0 = time.perf_counter()
        result = pick_batch_size(time_batch, candidates, steps)
        result["seconds"] = time.perf_counter() - t0
        result["steps"] = steps
        _calibrated[key] = result
        rates = ", ".join(f"{b}: {r:.3g}" for b, r in result["run_steps_per_s"].items())
        _log().info(
            "batch size %d from a %.1f s calibration over %d device(s) (run-steps/s %s)",
            result["batch_size"], result["seconds"], n_dev, rates,
        )  # fmt: skip
    return int(_calibrated[key]["batch_size"])


def last_calibrations() -> dict:
    """The calibrations of this process so far (structure, devices, candidates) -> result."""
    return dict(_calibrated)


def _log():
    import logging

    return logging.getLogger("hafc_jax.sweep")
