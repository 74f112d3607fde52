"""Online metrics (kept in the scan carry: memory flat in the horizon) and the saved history."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from .. import parameters as _names
from ..control import safe_norm

STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_NONFINITE = 2
STATUS_TRIM_FAILED = 3  # the run's flight condition does not trim: nothing was simulated
STATUS_NAMES = _names.STATUS_NAMES  # the one table (hafc_jax/parameters.py)


class Metrics(NamedTuple):
    """Per-run metrics (docs/controller.md defines each)."""

    ise: Array  # (3,) int omega_e^2 dt, (rad/s)^2 s
    max_abs_error: Array  # (3,) max |omega_e| over the step times, rad/s
    hf_fraction: Array  # energy fraction of the pitch-rate error above the HF cutoff
    hf_fraction_elevator: Array  # same for the elevator deviation from trim
    saturated_time_s: Array  # time with any surface command at its position limit
    weight_norm_peak: Array  # max ||W_d||_F
    weight_norm_final: Array
    weight_norm_peak_indirect: Array  # max ||Phi||_F
    weight_norm_final_indirect: Array
    indirect_error: Array  # ||Phi^T - [dA1 dA2 dB]||_F / ||[dA1 dA2 dB]||_F (nan: truth unknown)
    status: Array  # int32: 0 ok, 1 diverged (left the bounds), 2 non-finite, 3 trim failed
    failure_time_s: Array  # time of the first failure (inf when ok)
    pe_alpha0: Array  # (3,) Eq. (30) window mean of beta_d^T beta_d (shared by the axes)
    pe_alpha1: Array  # (3,) Eq. (62) window mean of Theta^T Theta (shared by the axes)
    pe_gamma: Array  # (3,) Eq. (29) window sup of |(e^T P b)_i| per axis
    pe_gamma_norm: Array  # Eq. (29) window sup of the full 2-norm ||e^T P b|| (all axes)
    # divergence seen by a gradient (issue 9, hafc_jax/tuning/objective.py): the bound usage
    # u = max(|omega|/bound_rate, |dalpha|, |dbeta|/bound_angle, |dV|/(frac V0), ||W||, ||Phi||
    # /bound_weight) at the step times while ok (u > 1 is a failure), and its smooth barrier
    bound_usage_peak: Array  # max u
    bound_barrier: Array  # sum over ok steps of dt max(0, u - BARRIER_START)^2, s
    elevator_energy: Array  # int (delta_e - delta_e,trim)^2 dt, rad^2 s (a control effort)


class History(NamedTuple):
    """Decimated time series (every ``save_every`` steps)."""

    t: Array  # (T,)
    omega: Array  # (T, 3)
    omega_ref: Array  # (T, 3)
    x: Array  # (T, 3) inversion trim-state deviations [V - V0, alpha - alpha0, beta - beta0]
    surfaces: Array  # (T, 3) actual positions, rad
    command: Array  # (T, 3) pilot command r
    weights_direct_selected: Array  # (T, 2): W_{q,q}, W_{q,delta_e}
    weights_indirect_selected: Array  # (T, 2): Phi entries of dA1_hat[q,q], dB_hat[q,delta_e]
    u_direct: Array  # (T, 3) direct adaptive signal u_d = W_d^T beta_d (Eq. (14)), rad/s^2


class FinalWeights(NamedTuple):
    """The adaptive weights at the end of the run (or at the freeze of a failed run)."""

    W: Array  # (46, 3) direct weights
    Phi: Array  # (n_theta, 3) indirect weights (Phi^T = [dA1_hat dA2_hat dB_hat], reduced basis)


class Trajectory(NamedTuple):
    metrics: Metrics
    history: History
    final: FinalWeights


class Accumulators(NamedTuple):
    """Running maxima and counters (sampled at the step times)."""

    max_abs_error: Array  # (3,)
    saturated_steps: Array
    wd_peak: Array
    phi_peak: Array
    gamma_sup: Array  # (3,)
    gamma_norm_sup: Array
    window_steps: Array
    failure_time: Array
    usage_peak: Array
    barrier: Array


# the bound usage above which bound_barrier grows (a fraction of every divergence bound)
BARRIER_START = 0.5


def init_accumulators() -> Accumulators:
    z = jnp.zeros(())
    return Accumulators(
        max_abs_error=jnp.zeros(3), saturated_steps=z, wd_peak=z, phi_peak=z,
        gamma_sup=jnp.zeros(3), gamma_norm_sup=z, window_steps=z, failure_time=jnp.asarray(jnp.inf),
        usage_peak=z, barrier=z,
    )  # fmt: skip


def safe_ratio(num: Array, den: Array) -> Array:
    return jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), 0.0)


def observe(
    acc: Accumulators,
    W: Array,
    Phi: Array,
    sig,
    was_ok,
    now_ok,
    in_window,
    t_next,
    usage=0.0,
    dt=0.0,
) -> Accumulators:
    """The running maxima and counters after one step, from the state and signals at t_k
    (counted only while the run was ok; a failure stamps its time). ``usage``: the bound
    usage at t_k (``_simulate.bound_usage``), ``dt`` the step (for the barrier)."""
    upd = was_ok
    excess = jnp.maximum(usage - BARRIER_START, 0.0)
    win = upd & (in_window > 0)
    return Accumulators(
        max_abs_error=jnp.where(
            upd, jnp.maximum(acc.max_abs_error, jnp.abs(sig.omega_e)), acc.max_abs_error
        ),
        saturated_steps=acc.saturated_steps + jnp.where(upd & jnp.any(sig.saturated), 1.0, 0.0),
        wd_peak=jnp.where(upd, jnp.maximum(acc.wd_peak, safe_norm(W)), acc.wd_peak),
        phi_peak=jnp.where(upd, jnp.maximum(acc.phi_peak, safe_norm(Phi)), acc.phi_peak),
        gamma_sup=jnp.where(win, jnp.maximum(acc.gamma_sup, jnp.abs(sig.ePb)), acc.gamma_sup),
        gamma_norm_sup=jnp.where(
            win, jnp.maximum(acc.gamma_norm_sup, safe_norm(sig.ePb)), acc.gamma_norm_sup
        ),
        window_steps=acc.window_steps + jnp.where(upd, in_window, 0.0),
        failure_time=jnp.where(was_ok & ~now_ok, t_next, acc.failure_time),
        usage_peak=jnp.where(upd, jnp.maximum(acc.usage_peak, usage), acc.usage_peak),
        barrier=acc.barrier + jnp.where(upd, dt * excess**2, 0.0),
    )


def finalize(acc: Accumulators, q, W, Phi, status, dt: float, indirect_error) -> Metrics:
    """Metrics from the final quadratures ``q`` and accumulators."""
    window = jnp.maximum(acc.window_steps * dt, dt)
    return Metrics(
        ise=q.ise,
        max_abs_error=acc.max_abs_error,
        hf_fraction=safe_ratio(q.hf_q, q.ise[1]),
        hf_fraction_elevator=safe_ratio(q.hf_e, q.energy_e),
        saturated_time_s=acc.saturated_steps * dt,
        weight_norm_peak=jnp.maximum(acc.wd_peak, safe_norm(W)),
        weight_norm_final=safe_norm(W),
        weight_norm_peak_indirect=jnp.maximum(acc.phi_peak, safe_norm(Phi)),
        weight_norm_final_indirect=safe_norm(Phi),
        indirect_error=indirect_error,
        status=status,
        failure_time_s=acc.failure_time,
        pe_alpha0=jnp.full(3, q.pe_beta / window),
        pe_alpha1=jnp.full(3, q.pe_theta / window),
        pe_gamma=acc.gamma_sup,
        pe_gamma_norm=acc.gamma_norm_sup,
        bound_usage_peak=acc.usage_peak,
        bound_barrier=acc.barrier,
        elevator_energy=q.energy_e,
    )
