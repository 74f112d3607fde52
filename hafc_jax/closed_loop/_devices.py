"""A batch split over every local device: one mesh axis, the batch axis, and no communication.

``simulate_batch`` runs the vmapped closed loop under ``jax.shard_map`` over a one-axis
``Mesh`` of the devices ``batch_devices()`` names (every local device of the default backend
unless ``HAFC_JAX_DEVICES`` says fewer). The shared, unbatched inputs (the aircraft tables, the
vector leaves) are replicated.

The unit a run's numbers depend on is the *block*, not the batch: XLA's CPU code rounds a
reduction differently for different row counts (a vmapped ``jnp.sum`` over 16 or more elements
differs in its last bit between 128 and 256 rows), so a batch is always computed as
``batch_blocks(n_devices)`` = lcm(n_devices, REPRODUCIBLE_BLOCKS) equal blocks by one
compiled program of one block per device, called once per group of blocks (``run_blocks``).
With REPRODUCIBLE_BLOCKS = 2, one device runs a batch as two half-batches in turn and two
devices run the halves side by side: the same program on the same rows, the same bytes on
the linear plant (tests/test_devices.py compares 1 and 2 host devices bitwise). Open: on the
GTM over 1.5-2 s every output differs between 1 and 2 host devices at the rounding level
(<= 3.5e-15 relative; docs/design.md, benchmarks/device_scaling.py reports it). Device counts
with another lcm (4 devices: 4 blocks) agree to rounding only.

On a CPU JAX sees one device unless told otherwise before it starts; ``hafc``'s entry point asks
for one host device per available core (``hafc_jax.host_devices``, through JAX's
``JAX_NUM_CPU_DEVICES``); docs/design.md says how to change it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import jax
import numpy as np

from ..host_devices import requested_devices

BATCH_AXIS = "batch"
# Every batch is computed as a multiple of this many equal blocks, whatever the device count
# (see the module docstring): 1 and 2 devices run the same block program.
REPRODUCIBLE_BLOCKS = 2


def batch_devices() -> tuple:
    """The devices a batch is split over: the default backend's local devices, the first
    ``HAFC_JAX_DEVICES`` of them when that is set (``1``: no sharding)."""
    devices = tuple(jax.local_devices())
    n = requested_devices()
    return devices if n is None else devices[: max(1, min(n, len(devices)))]


def shard_batch(fn: Callable, devices: Sequence) -> Callable:
    """``fn(shared_a, shared_b, batched_c, batched_d)`` jitted with its two batched arguments
    (and every output) split along their leading axis over ``devices``, the two shared ones
    replicated. The leading axis must be a multiple of ``len(devices)`` (``pad_rows``). With one
    device: plain ``jax.jit(fn)``."""
    devices = tuple(devices)
    if len(devices) <= 1:
        return jax.jit(fn)
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.asarray(devices, dtype=object), (BATCH_AXIS,))
    rep, split = PartitionSpec(), PartitionSpec(BATCH_AXIS)
    # check_vma off: the replicated tables enter a vmap over the batch and nothing is reduced
    # across devices, which the varying-axes checker does not need to prove.
    mapped = jax.shard_map(
        fn, mesh=mesh, in_specs=(rep, rep, split, split), out_specs=split, check_vma=False
    )
    r, s = NamedSharding(mesh, rep), NamedSharding(mesh, split)
    return jax.jit(mapped, in_shardings=(r, r, s, s), out_shardings=s)


# Rows computed together on one device: larger batches run as a sequence of chunks of this many
# rows (a vmap inside a ``lax.map``). The loop's state for a chunk stays in cache for the whole
# horizon; a 1024-row vmap leaves it (measured: the hybrid RLS GTM loop's CPU time per run-step
# 24.6 us as one 1024-row vmap, 16.8 us as 64-row chunks, 17.5 us for 256 rows as 64-row chunks,
# ad-hoc A/B runs; the benchmark that shows the flatness: benchmarks/gtm_throughput.py).
ROW_CHUNK = 64


def row_chunked(fn: Callable, chunk: int = ROW_CHUNK) -> Callable:
    """``fn(shared_a, shared_b, row_c, row_d)`` of one row, over a batch of rows (the leading
    axis of the last two arguments) ``chunk`` rows at a time: ``jax.vmap`` for a batch of at
    most ``chunk`` rows, else ``jax.lax.map(..., batch_size=chunk)`` (a remainder runs as one
    smaller vmap). A row's numbers depend on the chunking (the rounding of XLA's row reductions,
    see above), which is the same for the same block on 1 or 2 devices."""
    one = jax.vmap(fn, in_axes=(None, None, 0, 0))

    def batched(a, b, c, d):
        if leading_size((c, d)) <= chunk:
            return one(a, b, c, d)
        return jax.lax.map(lambda cd: fn(a, b, *cd), (c, d), batch_size=chunk)

    return batched


def batch_blocks(n_devices: int) -> int:
    """How many equal blocks a batch is computed as on ``n_devices`` devices."""
    return math.lcm(max(1, n_devices), REPRODUCIBLE_BLOCKS)


def padded_size(n: int, multiple: int) -> int:
    """``n`` rounded up to a multiple of ``multiple``."""
    return -(-n // multiple) * multiple


def run_blocks(call: Callable, n_devices: int, shared: tuple, batched: tuple):
    """``call(*shared, *batched_rows)`` over the batch as ``batch_blocks(n_devices)`` equal
    blocks, ``n_devices`` blocks per call (``call`` is ``shard_batch``'s function), the outputs
    concatenated in order. The batch is padded with copies of its last row to a whole number of
    blocks; a call whose rows are all padding is skipped; the padding is dropped."""
    n = leading_size(batched)
    k = batch_blocks(n_devices)
    block = -(-n // k)
    rows = block * n_devices  # per call
    batched = pad_rows(batched, block * k)
    outs = []
    for start in range(0, n, rows):
        part = jax.tree_util.tree_map(lambda x, a=start: x[a : a + rows], batched)
        outs.append(call(*shared, *part))
    if len(outs) == 1:
        out = outs[0]
    else:
        import jax.numpy as jnp

        out = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *outs)
    if leading_size(out) == n:
        return out
    return jax.tree_util.tree_map(lambda x: x[:n], out)


def pad_rows(tree, size: int):
    """Every leaf's leading axis padded to ``size`` by repeating its last row (the padded runs
    are copies, discarded by the caller, and never affect the others: each row is its own
    run)."""

    def pad(x):
        x = np.asarray(x) if not isinstance(x, jax.Array) else x
        n = x.shape[0]
        if n == size:
            return x
        idx = np.concatenate([np.arange(n), np.full(size - n, n - 1)])
        return x[idx]

    return jax.tree_util.tree_map(pad, tree)


def leading_size(tree) -> int:
    """The common leading axis of a batched pytree."""
    leaves = jax.tree_util.tree_leaves(tree)
    return int(np.shape(leaves[0])[0]) if leaves else 0
