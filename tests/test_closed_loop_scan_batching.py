"""The closed loop's scans are batched in one pass under ``vmap`` (``closed_loop._batching``).

``lax.scan``'s batching rule batches its body again for every carry that turns batched after a
step; the loop's carries that start as constants (a run's status and accumulators, the RK4
stages' zeros) made it batch the nested scans 13 times on the linear config (7 passes of the
innermost body), most of the loop's trace. ``batched_like`` makes those carries batched from the
start without changing a value.

The spy on ``jax._src.interpreters.batching.batch_jaxpr`` is JAX's internal API (what scan's
batching rule calls per pass): if JAX renames it, this test fails at the ``monkeypatch`` with
that name, and is to be moved to the new name, not removed.
"""

from __future__ import annotations

import collections

import jax
import jax.numpy as jnp
import numpy as np
from conftest import LINEAR_SWEEP_CONFIG
from jax._src.interpreters import batching

from hafc_jax.closed_loop import compiled_batch, default_params, inputs, load_config
from hafc_jax.closed_loop._batching import batched_like
from hafc_jax.closed_loop._params import RunParams


def test_batched_like_keeps_every_value_and_batches_under_vmap():
    tree = {
        "f": np.array([-0.0, 0.0, np.inf, -np.inf, np.nan, 1e-310, -3.5]),
        "i": np.array([0, -7, 2**31 - 1], dtype=np.int32),
        "b": np.array([True, False]),
        "s": np.float64(-0.0),
    }
    out = jax.jit(batched_like)(tree, jnp.float64(np.nan))  # a NaN ref: the value is not read
    for k, v in tree.items():
        assert np.asarray(out[k]).dtype == np.asarray(v).dtype
        assert np.asarray(out[k]).tobytes() == np.asarray(v).tobytes(), k  # -0.0 and NaN kept
    rows = jax.vmap(lambda r: batched_like(tree, r))(jnp.arange(3.0))
    for k, v in tree.items():  # batched: one copy of each leaf per row, the same bytes
        got = np.asarray(rows[k])
        assert got.shape == (3, *np.shape(v))
        assert all(got[j].tobytes() == np.asarray(v).tobytes() for j in range(3)), k
    assert batched_like(tree, ()) is tree  # nothing to take the batching from


def test_the_loops_scans_are_batched_once_each(tmp_path, monkeypatch):
    (tmp_path / "lin.toml").write_text(LINEAR_SWEEP_CONFIG)
    config = load_config(tmp_path / "lin.toml", overrides={"duration_s": 0.2})
    base = default_params(config)
    leaves = {k: jnp.full((2,), v, dtype=v.dtype) for k, v in base._asdict().items()}
    params = RunParams(**leaves)
    tables, vectors, cn = inputs(config, params)
    passes = collections.Counter()
    plain = batching.batch_jaxpr

    def counted(closed_jaxpr, *args, **kwargs):
        passes[id(closed_jaxpr.jaxpr)] += 1
        return plain(closed_jaxpr, *args, **kwargs)

    monkeypatch.setattr(batching, "batch_jaxpr", counted)
    compiled_batch(config).jitted.trace(tables, vectors, params, cn)  # trace only: no compile
    assert len(passes) >= 3  # blocks, steps, RK4 stages
    assert max(passes.values()) == 1, sorted(passes.values())  # 13 passes, [2, 4, 7], before
