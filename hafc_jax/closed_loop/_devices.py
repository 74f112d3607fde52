"""A batch as fixed-shape chunks, dealt round-robin over the local devices: the same bytes
however the work is split.

A row's numbers must not depend on its batch: not on the batch size, the number of devices,
where a resume started, or how a cluster split the work. XLA's CPU code for a vmapped program
depends on the program's row count (a 2-D ``jnp.sum`` rounds differently for 32 rows than for
16; a 1-row program is scalar code and differs in the last bit almost everywhere) and on how
it was partitioned (the per-device program of a 2-device ``shard_map`` differs from the same
function jitted for one device). So every batch is computed as **chunks of a size from a
fixed, short list** (``chunk_sizes``: 8 and 64 rows on a CPU), each by the same single-device
program, whatever the path:

- the batch is padded (copies of its last row, dropped afterwards) to whole chunks of the size
  ``chunk_rows`` picks; chunk ``i`` runs on device ``i mod n_devices``, each device's chunks in
  order in a thread of its own (XLA's CPU runtime runs a loop program inline in the calling
  thread, so one thread would run the devices one after the other); the outputs are
  concatenated in order on the first device;
- within a chunk a row's numbers do not depend on its position, and the listed sizes give the
  same numbers (checked on the GTM and the linear plant, every law, by
  ``tests/test_reproducibility.py``), so a row computed alone (padded to 8) equals the same row
  in a chunk of 64 of a 1000-row sweep, on one device or two, in this process or a cluster
  worker. A 1-row program (``simulate``, ``jax.grad`` of it) is not one of these: it agrees
  with a batch row to rounding (~1e-15), not bitwise.

Each device compiles the chunk program once per size (the persistent compilation cache keeps
them); a batch that fits one chunk runs on the first device only, so a small batch compiles
once. On a CPU JAX sees one device unless told otherwise before it starts; ``hafc``'s entry
point asks for one host device per available core (``hafc_jax.host_devices``, through JAX's
``JAX_NUM_CPU_DEVICES``); docs/design.md says how to change it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np

from ..host_devices import requested_devices

# The chunk sizes (rows of one compiled call). On a CPU, 64 rows keep a chunk's loop state in
# cache for the horizon (the hybrid RLS GTM loop: 16.8 us per run-step at 64 rows against 24.6
# as one 1024-row vmap, ad-hoc A/B runs) and 8 rows serve small batches (a tuner's starts): a
# 1-row batch padded to 8 costs ~1.5x a 1-row program, against ~6x padded to 64.
CHUNK_SIZES_CPU = (8, 64)
# On an accelerator wider chunks fill the device (not measured here: no GPU has been lent).
CHUNK_SIZES_ACCELERATOR = (8, 512, 4096)
# A size is used while it needs at most this many chunks per device; beyond, the next size.
CHUNKS_PER_DEVICE_BEFORE_WIDER = 3


def batch_devices() -> tuple:
    """The devices a batch is split over: the default backend's local devices, the first
    ``HAFC_JAX_DEVICES`` of them when that is set (``1``: one device)."""
    devices = tuple(jax.local_devices())
    n = requested_devices()
    return devices if n is None else devices[: max(1, min(n, len(devices)))]


def chunk_sizes(platform: str | None = None) -> tuple[int, ...]:
    """The chunk sizes of a platform (``jax.default_backend()`` when None)."""
    platform = jax.default_backend() if platform is None else platform
    return CHUNK_SIZES_CPU if platform == "cpu" else CHUNK_SIZES_ACCELERATOR


def chunk_rows(n_rows: int, n_devices: int, sizes: Sequence[int] | None = None) -> int:
    """The chunk size for a batch of ``n_rows`` over ``n_devices``: the smallest of ``sizes``
    that needs at most CHUNKS_PER_DEVICE_BEFORE_WIDER chunks per device, else the largest.
    Only throughput depends on it: every size gives the same numbers."""
    sizes = sorted(chunk_sizes() if sizes is None else sizes)
    per_device = -(-max(1, n_rows) // max(1, n_devices))
    for k in sizes:
        if per_device <= k * CHUNKS_PER_DEVICE_BEFORE_WIDER:
            return k
    return sizes[-1]


def run_chunked(
    program: Callable, shared: tuple, batched: tuple, devices: Sequence, sizes=None
) -> object:
    """``program(*shared, *rows)`` over the batch (the leading axis of every leaf of
    ``batched``) as chunks of ``chunk_rows`` rows, chunk ``i`` on ``devices[i % n]`` (a thread
    a device; under a trace, e.g. ``jax.eval_shape``, all in this thread), the outputs
    concatenated in order (on ``devices[0]``) with the padding dropped. ``program`` is a jitted
    function of one chunk (it compiles once per chunk size and device). ``sizes``: the chunk
    sizes allowed (default ``chunk_sizes()``); a program whose rows depend on its row count
    (the batched gradient's) passes one."""
    devices = tuple(devices) or batch_devices()
    traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(batched))
    host = not traced and all(d.platform == "cpu" for d in devices)
    if host:  # slices and padding in NumPy: no small XLA compilation per shape (same values)
        batched = jax.tree_util.tree_map(_to_host, batched)
    n = leading_size(batched)
    k = chunk_rows(n, len(devices), sizes)
    n_chunks = max(1, -(-n // k))
    batched = pad_rows(batched, n_chunks * k)
    used = devices[: min(len(devices), n_chunks)]

    def device_work(j: int) -> list:  # device j's chunks, in order
        placed = jax.device_put(shared, used[j])
        res = []
        for i in range(j, n_chunks, len(used)):
            rows = jax.tree_util.tree_map(lambda x, a=i * k: x[a : a + k], batched)
            res.append(program(*placed, *jax.device_put(rows, used[j])))
        return res

    if len(used) == 1 or traced:  # a trace is this thread's: no other thread may use it
        per_device = [device_work(j) for j in range(len(used))]
    else:  # one thread a device: XLA's CPU runtime runs a loop program inline (synchronously)
        with ThreadPoolExecutor(len(used)) as pool:
            per_device = list(pool.map(device_work, range(len(used))))
    outs = [per_device[i % len(used)][i // len(used)] for i in range(n_chunks)]
    if host and (len(outs) > 1 or n_chunks * k != n):
        join = functools.partial(_join_on_host, n=n, device=used[0])
        return jax.tree_util.tree_map(join, *outs)
    if len(outs) == 1:
        out = outs[0]
    else:
        import jax.numpy as jnp

        first = used[0]
        outs = [o if i % len(used) == 0 else jax.device_put(o, first) for i, o in enumerate(outs)]
        out = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *outs)
    if n_chunks * k == n:
        return out
    return jax.tree_util.tree_map(lambda x: x[:n], out)


def _to_host(x):
    """A concrete, strongly typed JAX array as NumPy (values and dtype unchanged); others as
    they are (a weakly typed leaf keeps its weak type, which a program's trace depends on)."""
    if isinstance(x, jax.Array) and not x.weak_type:
        return np.asarray(x)
    return x


def _join_on_host(*chunks, n: int, device):
    """The chunks' rows concatenated and the padding dropped in NumPy, back on ``device``."""
    if any(getattr(c, "weak_type", False) for c in chunks):
        import jax.numpy as jnp

        return jnp.concatenate([jax.device_put(c, device) for c in chunks])[:n]
    return jax.device_put(np.concatenate([np.asarray(c) for c in chunks])[:n], device)


def padded_size(n: int, multiple: int) -> int:
    """``n`` rounded up to a multiple of ``multiple``."""
    return -(-n // multiple) * multiple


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
