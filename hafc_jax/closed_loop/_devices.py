"""A batch split over every local device: one mesh axis, the batch axis, and no communication.

``simulate_batch`` runs the vmapped closed loop under ``jax.shard_map`` over a one-axis
``Mesh`` of the devices ``batch_devices()`` names (every local device of the default backend
unless ``HAFC_JAX_DEVICES`` says fewer). Each device runs the same program on its contiguous
slice of the batch, so a run's numbers do not depend on how many devices share the batch
(tests/test_devices.py compares 1 and 2 host devices bitwise). The shared, unbatched inputs
(the aircraft tables, the vector leaves) are replicated.

On a CPU JAX sees one device unless told otherwise before it starts; ``hafc``'s entry point asks
for one host device per available core (``hafc_jax.host_devices``, through JAX's
``JAX_NUM_CPU_DEVICES``); docs/design.md says how to change it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import numpy as np

from ..host_devices import requested_devices

BATCH_AXIS = "batch"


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


def padded_size(n: int, n_devices: int) -> int:
    """``n`` rounded up to a multiple of ``n_devices``."""
    return -(-n // n_devices) * n_devices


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
