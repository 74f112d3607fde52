"""Host values to JAX arrays without compiling (hafc_jax/host_arrays.py) and the host-side
set-up it serves: the same arrays as ``jnp.asarray`` and the same bytes as JAX's eager
operations, and nothing compiled on the way (issue 19 item 5)."""

from __future__ import annotations

import importlib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.host_arrays import device_array

ROOT = Path(__file__).resolve().parents[1]
atmosphere = importlib.import_module("hafc_jax.aircraft.atmosphere")


def _same(a, b) -> bool:
    return (a.dtype == b.dtype and a.shape == b.shape and a.weak_type == b.weak_type
            and np.asarray(a).tobytes() == np.asarray(b).tobytes())  # fmt: skip


@pytest.mark.parametrize(
    "value, dtype",
    [(1.5, np.float64), (3, np.int32), (True, np.bool_), (np.arange(4.0), None),
     (np.arange(6, dtype=np.int64).reshape(2, 3), np.float64), ([0.1, 0.2], np.float64),
     (np.float64(2.0), None)],
)  # fmt: skip
def test_device_array_is_jnp_asarray(value, dtype):
    assert _same(device_array(value, dtype), jnp.asarray(value, dtype))
    x = jnp.asarray(np.linspace(0, 1, 3))
    assert _same(device_array(x, np.float32), jnp.asarray(x, np.float32))
    # under a trace it is jnp.asarray itself
    assert float(jax.jit(lambda v: device_array(v, np.float64) * 2)(1.0)) == 2.0


def test_the_host_set_up_compiles_nothing():
    from hafc_jax.closed_loop import default_params, load_config
    from hafc_jax.closed_loop._params import vector_leaves
    from hafc_jax.tuning.tuner import run_rows

    cfg = load_config(ROOT / "configs" / "gtm_damaged_wing.toml")
    compiled = []
    names = ("/jax/core/compile/backend_compile_duration",
             "/jax/compilation_cache/compile_requests_use_cache")  # fmt: skip
    jax.monitoring.register_event_listener(
        lambda name, **kw: compiled.append(name) if name in names else None
    )
    jax.monitoring.register_event_duration_secs_listener(
        lambda name, secs, **kw: compiled.append(name) if name in names else None
    )
    default_params(cfg, gamma=123.0, seed=7)
    vector_leaves(cfg)
    run_rows(cfg, 5, {"gamma": np.linspace(1, 2, 5)})
    assert compiled == []
    jax.jit(lambda v: v * 3.0)(np.arange(7.0))  # a new function compiles: the test can fail
    assert compiled


def test_the_atmosphere_in_numpy_is_the_eager_jax_one_bit_for_bit():
    alts = np.concatenate([np.linspace(0.0, 40000.0, 801), [1000.0, 1234.5678, 36089.0]])
    for a in alts:
        j = atmosphere.atmosphere(jnp.asarray(a, jnp.float64))
        n = atmosphere.atmosphere(np.float64(a))
        for x, y in zip(j, n, strict=True):
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes(), a


def test_params_of_is_the_eager_to_params_bit_for_bit():
    from hafc_jax.tuning.gradient import params_of, to_params

    x = np.random.default_rng(3).uniform(-3.0, 10.3, (257, 3))
    coords = ("log", "linear", "log")
    eager = np.asarray(to_params(jnp.asarray(x), coords))
    assert params_of(x, coords).tobytes() == eager.tobytes()


def test_the_engine_angles_in_numpy_are_jnp_deg2rad():
    from hafc_jax.aircraft.tables import load_airframe_json, load_gtm

    frame = load_gtm().airframe
    eng = load_airframe_json()["engines"]
    ref = jnp.deg2rad(jnp.asarray([eng["left_angles_deg"], eng["right_angles_deg"]]))
    assert _same(frame.engine_angles, ref)


def test_the_gtm_model_first_loaded_under_a_trace_is_concrete():
    # its leaves reach the device by jax.device_put, which under a trace gives tracers: the
    # cached model must not keep them (a sweep's first load can be inside its shape probe)
    from hafc_jax.aircraft import tables

    tables.load_gtm.cache_clear()
    jax.eval_shape(lambda x: x + tables.load_gtm().airframe.span, 1.0)
    leaves = jax.tree_util.tree_leaves(tables.load_gtm())
    assert leaves and all(not isinstance(x, jax.core.Tracer) for x in leaves)
