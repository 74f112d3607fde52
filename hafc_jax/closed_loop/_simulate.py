"""One pure closed-loop step under lax.scan; simulate, batches, and the compiled functions.

The step composes the parts: ``_rk4`` integrates ``_loop.vector_field`` (plant, actuators,
controller, laws, metric filters) over one dt, the bounds check freezes a failed run, and the
metric observers (hafc_jax/metrics/, ``_metrics.observe``) update their running accumulators.
Every compiled function is keyed by the static ``Structure`` alone; all numbers are arguments
(``Params``), so a new learning rate, gain, bound or flight condition never recompiles.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .. import control
from ..cache.programs import DiskProgram
from ..control import fixed_order_sum, safe_norm
from ..metrics import Sample, Step
from . import _controller as controller
from . import _laws as laws
from ._batching import batched_like
from ._config import ConfigError, SimConfig
from ._delay import push
from ._devices import batch_devices, run_chunked
from ._loop import LoopState, Signals, StepContext, damage_level, initial_state, vector_field
from ._metrics import (
    STATUS_DIVERGED,
    STATUS_NONFINITE,
    STATUS_TRIM_FAILED,
    FinalWeights,
    Trajectory,
    finalize,
    history_sample,
    init_accumulators,
    observe,
)
from ._numbers import (
    ConditionNumbers,
    aircraft_tables,
    condition_numbers,
    plant_and_model,
    plant_of,
    traced_condition_numbers,
)
from ._params import Params, RunParams, _concrete, to_params, vector_leaves
from ._rk4 import axpy, rk4_increment
from ._structure import Structure, structure

tmap = jax.tree_util.tree_map


GUST_STREAM = 2**31 - 1  # the turbulence's noise stream of a run's key (never a step index)


def _all_finite(tree) -> Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]
    return jnp.all(jnp.stack(leaves))


def _weight_norms(s: Structure, z: LoopState) -> list[Array]:
    """The Frobenius norms of what the laws bound (``Law.bounded``), in law order."""
    return [safe_norm(a) for a in laws.bounded(s, z.laws)]


def _within_bounds(s: Structure, params: Params, z: LoopState, x: Array, omega: Array) -> Array:
    b = params.bounds
    V0 = params.model.scales.speed_trim
    ok = jnp.all(jnp.abs(omega) <= b.rate)
    ok &= jnp.all(jnp.abs(x[1:]) <= b.angle)
    ok &= jnp.abs(x[0]) <= b.speed_fraction * V0
    for norm in _weight_norms(s, z):
        ok &= norm <= b.weight
    return ok


def bound_usage(s: Structure, params: Params, z: LoopState, x: Array, omega: Array) -> Array:
    """The largest fraction of a divergence bound in use (> 1: outside, ``_within_bounds``)."""
    b = params.bounds
    V0 = params.model.scales.speed_trim
    return jnp.max(
        jnp.concatenate([
            jnp.abs(omega) / b.rate, jnp.abs(x[1:]) / b.angle,
            jnp.stack([jnp.abs(x[0]) / (b.speed_fraction * V0),
                       *(norm / b.weight for norm in _weight_norms(s, z))]),
        ])
    )  # fmt: skip


def _indirect_error(s: Structure, plant, params: Params, Phi: Array) -> Array:
    """||Phi^T - [dA1 dA2 dB]||_F / ||[dA1 dA2 dB]||_F at the end (reduced basis only; the
    plant says what the truth is and whether it is known: nan otherwise)."""
    if s.basis.name != "reduced":
        return jnp.asarray(jnp.nan)
    level = damage_level(plant, params, jnp.asarray(s.n_steps * s.dt))
    truth, valid = plant.indirect_truth(params.plant, params.model, level)
    err = jnp.sqrt(fixed_order_sum((Phi.T - truth) ** 2))
    tn = safe_norm(truth)
    rel = jnp.where(tn > 0, err / jnp.where(tn > 0, tn, 1.0), err)
    return jnp.where(valid, rel, jnp.nan)


def _selected_indices(s: Structure) -> tuple[tuple, tuple]:
    """(row, col) in W_d of W_{q,q}, W_{q,delta_e}; in Phi of dA1[q,q], dB[q,delta_e]."""
    wd = ((control.sigma_pi_index("omega", 1), 1), (control.sigma_pi_index("delta", 1), 1))
    ph = ((s.basis.index("omega", 1), 1), (s.basis.index("delta", 1), 1))
    return wd, ph


def _step_context(s: Structure, plant, params: Params, keys, window, buf, i, t) -> StepContext:
    """Step ``i``'s inputs at ``t = i dt``: the pilot's command, the damage, the gyro noise and
    gust draws of the run's streams (``keys``: the noise's and the gusts'), whether ``t`` lies
    in the PE window, the delay buffer."""
    key, gust_key = keys
    noise = params.disturbance.gyro_noise_std * jax.random.normal(jax.random.fold_in(key, i), (3,))
    in_window = ((t >= window[0]) & (t < window[1])).astype(jnp.float64)
    if s.turbulence == "dryden":  # its own stream of the run's seed, one draw a step
        gust_noise = jax.random.normal(jax.random.fold_in(gust_key, i), (4,)) / jnp.sqrt(s.dt)
    else:
        gust_noise = jnp.zeros(0)
    return StepContext(
        t_step=t,
        command=controller.pilot_command(s, params.command, params.gains.ref_a, t),
        damage_on=damage_level(plant, params, t),
        noise=noise,
        buffer=buf,
        u_step=jnp.zeros(3),
        in_window=in_window,
        gust_noise=gust_noise,
    )


def _guarded(s: Structure, plant, params: Params, old, new):
    """The step's divergence guard: ``new = (z_new, buf_new)`` is kept only while the run is ok
    and stays finite and within bounds; else the run freezes at ``old = (z, buf, status)`` with
    the first failure's status. Returns (z, buf, status, was_ok, now_ok)."""
    z, buf, status = old
    z_new, buf_new = new
    meas = plant.sense(params.plant, z_new.plant)
    finite = _all_finite(z_new) & _all_finite(buf_new)
    inside = _within_bounds(s, params, z_new, meas.x, meas.omega)
    code = jnp.where(finite, jnp.where(inside, 0, STATUS_DIVERGED), STATUS_NONFINITE)
    was_ok = status == 0
    now_ok = was_ok & (code == 0)
    z_next = tmap(lambda a, b: jnp.where(now_ok, a, b), z_new, z)
    buf_next = jnp.where(now_ok, buf_new, buf)
    status_next = jnp.where(was_ok, code, status).astype(jnp.int32)
    return z_next, buf_next, status_next, was_ok, now_ok


def run(s: Structure, plant, params: Params, initial: LoopState | None = None) -> Trajectory:
    """The whole simulation of one run (pure; jit/vmap/grad it, or use the cached wrappers).

    ``initial``: the loop's state at t = 0 (default ``_loop.initial_state``: the plant at its
    trim, every controller state zero), e.g. to start the weights elsewhere."""
    dt = s.dt
    c = controller.constants(params, s)
    z0 = initial_state(s, plant, params) if initial is None else initial
    buf0 = jnp.broadcast_to(params.model.surfaces_trim, (s.delay_buffer_len, 3))
    key = jax.random.PRNGKey(params.disturbance.seed)
    gust_key = jax.random.fold_in(key, GUST_STREAM)  # apart from the gyro noise's fold_in(key, i)
    wd_i, ph_i = _selected_indices(s)
    w_start, w_end = params.monitor.pe_window[0], params.monitor.pe_window[1]

    def step(carry, i):
        z, buf, status, acc = carry
        t = i * dt
        ctx = _step_context(s, plant, params, (key, gust_key), (w_start, w_end), buf, i, t)

        def f(zs, ts, u_step, first):
            dz, sig = vector_field(s, plant, params, c, zs, ts, ctx._replace(u_step=u_step), first)
            return dz, sig, sig.u_cmd

        incr, k1, s1 = rk4_increment(f, z, t, dt, Signals.zeros(), jnp.zeros(3))
        if s.controller == "sampled":  # its states take one forward-Euler step per sample
            incr = incr._replace(
                omega_m=k1.omega_m, integral=k1.integral, laws=k1.laws, accel_z=k1.accel_z
            )
        z_new = axpy(z, dt, incr)
        if s.actuator == "ideal":  # positions for beta_d's C3: the last applied command
            z_new = z_new._replace(surfaces=s1.applied)
        buf_new = push(buf, s1.u_cmd)

        z_next, buf_next, status_next, was_ok, now_ok = _guarded(
            s, plant, params, (z, buf, status), (z_new, buf_new)
        )
        usage = bound_usage(s, params, z, s1.x, s1.omega)
        W, Phi = laws.slot_weights(s, z.laws, "direct"), laws.slot_weights(s, z.laws, "model")
        acc_next = observe(
            acc,
            Step(
                sig=s1,
                W=W,
                Phi=Phi,
                was_ok=was_ok,
                now_ok=now_ok,
                in_window=ctx.in_window,
                t_next=t + dt,
                usage=usage,
                dt=dt,
            ),
        )
        return (z_next, buf_next, status_next, acc_next), history_sample(
            Sample(t, s1, W, Phi, (wd_i, ph_i))
        )

    if s.checkpoint:
        step = jax.checkpoint(step)

    # history: the first step of every block of save_every steps; a duration that is not a
    # whole number of blocks runs its remaining steps as one shorter block (one more sample)
    n_blocks, n_rest = divmod(s.n_steps, s.save_every)

    def block(carry, j):
        idx = j * s.save_every + jnp.arange(s.save_every)
        carry, outs = jax.lax.scan(step, carry, idx)
        return carry, tmap(lambda a: a[0], outs)

    carry = (z0, buf0, jnp.asarray(0, jnp.int32), init_accumulators())
    carry = batched_like(carry, params)  # one batching pass of the scans under vmap
    carry, history = jax.lax.scan(block, carry, jnp.arange(n_blocks))
    if n_rest:
        carry, rest = jax.lax.scan(step, carry, n_blocks * s.save_every + jnp.arange(n_rest))
        history = tmap(lambda a, b: jnp.concatenate([a, b[:1]]), history, rest)
    z, _, status, acc = carry
    W, Phi = laws.slot_weights(s, z.laws, "direct"), laws.slot_weights(s, z.laws, "model")
    metrics = finalize(z.metrics, acc, W, Phi, status, dt, _indirect_error(s, plant, params, Phi))
    return Trajectory(metrics=metrics, history=history, final=FinalWeights(W=W, Phi=Phi))


def run_condition(s: Structure, plant, tables, vectors, rp: RunParams, cn: ConditionNumbers):
    """``run`` from the run parameters and its condition's numbers; a condition that did not
    trim gets STATUS_TRIM_FAILED (its numbers are the failed solve's: not a flight)."""
    pp, model = plant_and_model(s, cn, rp.damage_case, rp.damage_onset_s, tables)
    traj = run(s, plant, to_params(rp, vectors, pp, model))
    status = jnp.where(cn.converged, traj.metrics.status, STATUS_TRIM_FAILED).astype(jnp.int32)
    return traj._replace(metrics=traj.metrics._replace(status=status))


def _structure_of(config_or_structure) -> Structure:
    if isinstance(config_or_structure, Structure):
        return config_or_structure
    return structure(config_or_structure)


@functools.lru_cache(maxsize=64)
def _compiled(s: Structure):
    return DiskProgram(functools.partial(run_condition, s, plant_of(s)), "closed_loop.run", s)


@functools.lru_cache(maxsize=64)
def _compiled_batch(s: Structure):
    fn = functools.partial(run_condition, s, plant_of(s))
    return DiskProgram(jax.vmap(fn, in_axes=(None, None, 0, 0)), "closed_loop.batch", s)


@functools.lru_cache(maxsize=64)
def _compiled_params(s: Structure):
    return jax.jit(functools.partial(run, s, plant_of(s)))


def compiled(config_or_structure):
    """The jitted single run of a structure: (tables, vectors, run_params, numbers) ->
    Trajectory. One per Structure: configs that differ in numbers share it."""
    return _compiled(_structure_of(config_or_structure))


def compiled_batch(config_or_structure):
    """The jitted program of one chunk: run_params and numbers with a leading batch axis (the
    tables and vector leaves shared). ``simulate_batch`` calls it on chunks of the sizes in
    ``_devices.chunk_sizes`` only (``_devices.run_chunked``), which is what makes a row's
    numbers independent of its batch; calling it on another row count is allowed but gives
    that count's rounding."""
    return _compiled_batch(_structure_of(config_or_structure))


def _condition_numbers(s: Structure, rp: RunParams) -> ConditionNumbers:
    """The condition numbers of ``rp``: from the caches (host side) when eas_kt, altitude_ft and
    damage_case are values, else solved inside the trace (``traced_condition_numbers``: the
    flight condition differentiable); damage_case is always a value."""
    e, a, k = (_concrete(x) for x in (rp.eas_kt, rp.altitude_ft, rp.damage_case))
    if k is None or (k.ndim and (e is None or a is None) and np.unique(k).size > 1):
        raise ConfigError(
            "damage_case picks the damaged aircraft and cannot be traced (jit, vmap or grad over"
            " it), nor differ between the runs of a traced flight condition: give it as a value;"
            " every other run parameter, eas_kt and altitude_ft included, may be traced"
        )
    if e is None or a is None:
        return traced_condition_numbers(s, rp.eas_kt, rp.altitude_ft, int(k.ravel()[0]))
    cn = condition_numbers(s, e, a, k)
    return tmap(lambda x: x[0], cn) if e.ndim == 0 else cn


def inputs(config: SimConfig, rp: RunParams) -> tuple[Any, Any, ConditionNumbers]:
    """(tables, vector leaves, condition numbers) of ``rp``: the host-side part of a run (the
    trims, cached per condition; inside the trace where the condition is traced). Numbers have
    a leading axis when ``rp``'s leaves do."""
    s = structure(config)
    return aircraft_tables(s), vector_leaves(config), _condition_numbers(s, rp)


def check_precision() -> None:
    """Refuse to run in float32 by accident: float64 is the engine's precision."""
    import hafc_jax

    if hafc_jax.float32_by_accident():
        raise ConfigError(
            "JAX is in float32: call hafc_jax.enable_x64() before simulating (or set"
            " HAFC_JAX_X64=0 to ask for float32, for throughput studies only)"
        )


def simulate(config: SimConfig, params: RunParams, *, jit: bool = True) -> Trajectory:
    """Run one closed-loop simulation (``jit=False``: the same code un-jitted, for checks)."""
    check_precision()
    s = structure(config)
    tables, vectors, cn = inputs(config, params)
    if not jit:
        return run_condition(s, plant_of(s), tables, vectors, params, cn)
    return compiled(s)(tables, vectors, params, cn)


def simulate_batch(config: SimConfig, params: RunParams, devices=None) -> Trajectory:
    """Run a batch (every leaf of ``params`` with the same leading axis). Each run is simulated
    in the trim of its own flight condition and damage case. The batch is computed as chunks
    of fixed sizes dealt over ``devices`` (default ``batch_devices()``;
    ``_devices.run_chunked``): a run's numbers are the same bytes whatever the batch, the
    number of devices or the process it runs in."""
    check_precision()
    s = structure(config)
    tables, vectors, cn = inputs(config, params)
    devices = batch_devices() if devices is None else tuple(devices)
    return run_chunked(compiled_batch(s), (tables, vectors), (params, cn), devices)


def resolve(config: SimConfig, params: RunParams) -> Params:
    """The nested ``Params`` of one run (host side: its condition trimmed), for
    ``simulate_params``: every leaf (matrices, trim state, multisine frequencies, ...) can then
    be traced. On the GTM the aircraft tables are in ``Params.plant.gtm``."""
    s = structure(config)
    tables, vectors, cn = inputs(config, params)
    pp, model = plant_and_model(s, cn, params.damage_case, params.damage_onset_s, tables)
    return to_params(params, vectors, pp, model)


def simulate_params(s: Structure | SimConfig, params: Params) -> Trajectory:
    """Run from the nested ``Params`` (jitted per structure)."""
    check_precision()
    return _compiled_params(_structure_of(s))(params)


def ise_pitch(config: SimConfig, params: RunParams) -> Array:
    """Pitch-rate ISE as a differentiable function of the params (e.g. jax.grad wrt gamma)."""
    return simulate(config, params).metrics.ise[1]
