"""Batch size from a memory estimate, and the split of the remaining work into chunks.

A sweep's chunk (``batch_size`` combinations) is computed by ``simulate_batch`` as compiled
chunks of fixed sizes dealt over the devices (``closed_loop._devices``): the batch size decides
only how much is held and written at a time, never a run's numbers. A size chosen here is a
multiple of the largest compiled chunk times the devices (no padding in a full chunk); a size
given by the user (``--batch-size``) is taken as is (the last compiled chunk is padded with
copies that are dropped).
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
    from hafc_jax.closed_loop import batch_devices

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
    """What every chosen batch is a multiple of: the largest compiled chunk
    (``closed_loop._devices.chunk_sizes``) on each device, so that no call is padded."""
    from hafc_jax.closed_loop import chunk_sizes

    return max(chunk_sizes()) * (n_batch_devices() if n_devices is None else n_devices)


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
