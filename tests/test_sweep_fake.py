"""A TEST-ONLY FAKE of the closed loop's batched simulate, for testing the sweep/HDF5 machinery.

It follows the contract of docs/design.md (``simulate_batch(config, params) ->
Trajectory(metrics, history)``, every leaf with a leading batch axis) but computes cheap,
deterministic closed forms of the parameters: it is *not* a simulation of anything, and no
result about the aircraft or the paper may be drawn from it. The real closed loop is tested
end to end in tests/test_cli_sweep_e2e.py.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import BaseModel, ConfigDict


class FakeConfig(BaseModel):
    model_config = ConfigDict(frozen=True)
    n_time: int = 12
    dt: float = 0.1
    n_weights: int = 2


class FakeParams(NamedTuple):
    gamma: jax.Array
    mu: jax.Array
    lam: jax.Array
    eta: jax.Array
    r: jax.Array
    doublet_amplitude: jax.Array
    delay_s: jax.Array
    gyro_noise_std: jax.Array
    damage_case: jax.Array
    seed: jax.Array


class FakeMetrics(NamedTuple):
    ise: jax.Array  # (3,)
    hf_fraction: jax.Array
    status: jax.Array  # int32
    saturated: jax.Array  # bool: the writer must store it as uint8


class FakeHistory(NamedTuple):
    t: jax.Array
    omega: jax.Array  # (T, 3)
    surfaces: jax.Array  # (T, 3)
    weights_direct_selected: jax.Array  # (T, k)


class FakeTrajectory(NamedTuple):
    metrics: FakeMetrics
    history: FakeHistory


def fake_default_params(config: FakeConfig | None = None) -> FakeParams:
    f = lambda v: jnp.asarray(v, jnp.float64)  # noqa: E731
    i = lambda v: jnp.asarray(v, jnp.int32)  # noqa: E731
    return FakeParams(f(0.0), f(0.0), f(0.0), f(0.0), f(0.0), f(0.05), f(0.0), f(0.0), i(1), i(0))


def _one(config: FakeConfig, p: FakeParams) -> FakeTrajectory:
    t = jnp.arange(config.n_time) * config.dt
    g = jnp.log1p(p.gamma)
    q = p.doublet_amplitude * jnp.sin(t * (1.0 + g)) * jnp.exp(-p.mu * t) + 1e-3 * p.seed
    omega = jnp.stack([0.1 * q, q, -0.2 * q + p.r * 1e-6], axis=-1)
    surfaces = jnp.stack([0.0 * t + p.damage_case, 2 * q, p.eta + 0 * t], axis=-1)
    w = jnp.stack([jnp.tanh(g * t + k + p.lam) for k in range(config.n_weights)], axis=-1)
    ise = jnp.sum(omega**2, axis=0) * config.dt / (1.0 + g)
    metrics = FakeMetrics(
        ise=ise,
        hf_fraction=g / (1.0 + g + p.mu),
        status=jnp.where(p.gamma > 1e5, 1, 0).astype(jnp.int32),
        saturated=p.gamma > 100.0,
    )
    return FakeTrajectory(metrics, FakeHistory(t, omega, surfaces, w))


fake_simulate_batch = jax.jit(jax.vmap(_one, in_axes=(None, 0)), static_argnums=0)


def run_fake_sweep(path, spec_text: str, sim=fake_simulate_batch, config=None, **kw):
    """``run_sweep`` of a spec text on the fake (no progress bar unless asked)."""
    from hafc_jax.sweep import Engine, Options, loads_spec, run_sweep

    kw.setdefault("progress", False)
    spec = loads_spec(spec_text) if isinstance(spec_text, str) else spec_text
    engine = Engine(config or FakeConfig(), fake_default_params(), sim, kw.pop("prepare", None))
    return run_sweep(spec, path, engine, Options(**kw))


class Interrupt(Exception):
    """What the failing fake raises."""


def failing_simulate(gamma_trigger: float, exc: type[BaseException] = Interrupt):
    """The fake, raising ``exc`` when a chunk holds ``gamma == gamma_trigger`` (an interrupted
    sweep: a crash or Ctrl-C in the middle of the grid)."""

    def simulate(config, params):
        # the runner hands NumPy arrays (its shape probe hands tracers, never interrupted)
        if isinstance(params.gamma, np.ndarray) and np.any(params.gamma == gamma_trigger):
            raise exc("simulated interruption")
        return fake_simulate_batch(config, params)

    return simulate


def test_fake_follows_the_batched_contract():
    config = FakeConfig()
    base = fake_default_params()
    params = FakeParams(*[jnp.broadcast_to(x, (4,)) for x in base])
    out = fake_simulate_batch(config, params)
    assert out.metrics.ise.shape == (4, 3)
    assert out.history.omega.shape == (4, config.n_time, 3)
    assert out.history.t.shape == (4, config.n_time)
