"""The closed loop as one ODE: plant, actuators, controller, adaptive laws, metric filters.

``vector_field`` composes the parts (each owns one concept) and returns the time derivative of
every state and the algebraic signals the observers read. Update order inside one evaluation
(docs/controller.md): measure -> controller (reference model and error -> PI -> bases ->
revised model -> inversion) -> delay -> actuators/plant -> adaptive-law derivatives (they use the
actual surfaces, so no algebraic loop) -> the metric observers' ODE states (filters,
quadratures).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from .. import control
from ..aircraft.actuators import ActuatorParams, actuator_rate, saturated
from ..aircraft.turbulence import N_STATES as N_GUST_STATES
from ..laws import LawSignals
from ..metrics import Stage
from . import _controller as controller
from . import _laws as laws
from . import _metrics
from ._delay import delayed_command
from ._params import Params
from ._structure import Structure


class LoopState(NamedTuple):
    plant: Any
    surfaces: Array  # (3,) actual surface positions (actuator states), rad
    omega_m: Array  # (3,) reference model
    integral: Array  # (3,) int omega_e
    laws: tuple  # every adaptive law's state, in the order of Structure.laws
    accel_z: Array  # (3,) derivative filter state
    metrics: tuple  # every metric observer's ODE states (hafc_jax/metrics/), registry order
    gust: Array  # (6,) Dryden filter states (aircraft/turbulence.py); (0,) without turbulence


class StepContext(NamedTuple):
    """Per-step inputs held over the RK4 stages."""

    t_step: Array  # t_k
    command: Array  # (3,) pilot command sampled at t_k (doublet) -- multisine is evaluated
    damage_on: Array  # the plant's damage level held over the step
    noise: Array  # (3,) gyro noise sample held over the step
    buffer: Array  # (N, 3) past commands
    u_step: Array  # (3,) command at t_k (set after the first stage)
    in_window: Array  # PE window indicator at t_k
    gust_noise: Array  # (4,) unit-intensity white noise held over the step; (0,) without


class Signals(NamedTuple):
    """Algebraic signals at one evaluation (for metrics and history)."""

    omega: Array
    omega_m: Array
    x: Array
    omega_e: Array
    command: Array
    u_cmd: Array
    applied: Array
    saturated: Array
    ePb: Array
    u_d: Array  # (3,) direct adaptive signal (the laws' increments; zero when none has one)

    @classmethod
    def zeros(cls) -> Signals:
        v = jnp.zeros(3)
        return cls(
            omega=v, omega_m=v, x=v, omega_e=v, command=v, u_cmd=v, applied=v,
            saturated=jnp.zeros(3, dtype=bool), ePb=v, u_d=v,
        )  # fmt: skip


def initial_state(structure: Structure, plant, params: Params) -> LoopState:
    """The loop at t = 0: the plant at its trim, every controller state at zero, the laws'
    states their own ``init`` (zero weights, R(0) = r I)."""
    zero3 = jnp.zeros(3)
    return LoopState(
        plant=plant.init(params.plant), surfaces=params.model.surfaces_trim, omega_m=zero3,
        integral=zero3, laws=laws.init_states(structure, params), accel_z=zero3,
        metrics=_metrics.ode_init(),
        gust=jnp.zeros(N_GUST_STATES if structure.turbulence == "dryden" else 0),
    )  # fmt: skip


def damage_level(plant, params: Params, t: Array) -> Array:
    """The plant's damage blend at time t (held over a step)."""
    reached = (t >= params.damage.onset_s).astype(jnp.float64)
    return plant.damage_level(params.damage.case, reached)


def actuator_params(params: Params) -> ActuatorParams:
    a = params.actuation
    return ActuatorParams(
        time_constant=jnp.full(3, a.tau_s),
        rate_limit=a.rate_limit,
        lower=-a.position_limit,
        upper=a.position_limit,
    )


def vector_field(
    structure: Structure,
    plant,
    params: Params,
    c: controller.Constants,
    z: LoopState,
    t: Array,
    ctx: StepContext,
    first_stage: Array,
) -> tuple[LoopState, Signals]:
    """d z / dt at stage time t (and the algebraic signals)."""
    meas = plant.sense(params.plant, z.plant)  # no derivative: computed once, below
    omega = meas.omega + ctx.noise
    command = (
        ctx.command
        if structure.command == "doublet"
        else controller.pilot_command(structure, params.command, params.gains.ref_a, t)
    )
    out = controller.output(structure, params, c, meas, omega, command, z, ctx.damage_on, plant)

    u_cmd, applied, d_surf, sat = _actuation(structure, params, out.u_cmd, z.surfaces, t, ctx,
                                             first_stage)  # fmt: skip

    if structure.turbulence == "dryden":  # the gust filters and the air mass they move
        f = c.dryden
        d_gust = f.A @ z.gust + f.B @ ctx.gust_noise
        d_plant = plant.derivative(params.plant, z.plant, applied, ctx.damage_on, f.C @ z.gust)
    else:
        d_gust = z.gust
        d_plant = plant.derivative(params.plant, z.plant, applied, ctx.damage_on)
    d_integral = control.integrator_derivative(out.omega_e, sat)

    # adaptive laws (the angular-acceleration estimate: the plant's own, or the derivative
    # filter of the measured rates, whose state runs whether a law reads it or not)
    surf_dev = applied - params.model.surfaces_trim
    bases = out.bases
    Theta = control.indirect_regressor(bases.basis_values, bases.x_scale, omega, meas.x, surf_dev)
    if structure.accel_estimate == "ideal":
        omega_dot_hat, d_accel_z = plant.rates(d_plant), jnp.zeros(3)
    else:
        omega_dot_hat, d_accel_z = control.acceleration.filter_estimate(
            params.actuation.accel_filter_tau_s, z.accel_z, omega
        )
    sig_laws = LawSignals(
        bases=bases, ePb=out.ePb, Theta=Theta, omega=omega, x=meas.x, surf_dev=surf_dev,
        omega_dot_hat=omega_dot_hat, nominal=out.nominal,
    )  # fmt: skip
    d_laws = laws.derivatives(structure, params, z.laws, sig_laws)

    stage = Stage(omega_e=out.omega_e, surf_dev=surf_dev, in_window=ctx.in_window,
                  hf_cutoff=c.hf_cutoff, beta_d=bases.beta_d, Theta=Theta)  # fmt: skip
    d_metrics = _metrics.ode_derivative(z.metrics, stage)

    dz = LoopState(
        plant=d_plant, surfaces=d_surf, omega_m=out.d_omega_m, integral=d_integral, laws=d_laws,
        accel_z=d_accel_z, metrics=d_metrics, gust=d_gust,
    )  # fmt: skip
    sig = Signals(
        omega=meas.omega, omega_m=z.omega_m, x=meas.x, omega_e=out.omega_e, command=command,
        u_cmd=u_cmd, applied=applied, saturated=sat, ePb=out.ePb, u_d=out.u_d,
    )  # fmt: skip
    return dz, sig


def _actuation(structure: Structure, params: Params, u_cmd, surfaces, t, ctx: StepContext,
               first_stage):  # fmt: skip
    """The transport delay and the actuators (``first_stage`` is traced: the RK4 stages run as
    a scan): the command (held over the step by a sampled controller), the surfaces applied,
    their rates and which are saturated."""
    if structure.controller == "sampled":  # the command is held over the step
        u_cmd = jnp.where(first_stage, u_cmd, ctx.u_step)
    u_step = jnp.where(first_stage, u_cmd, ctx.u_step)
    u_del = delayed_command(
        u_cmd, t - ctx.t_step, u_step, ctx.buffer, params.disturbance.delay_s, structure.dt
    )
    act = actuator_params(params)
    lim = params.actuation.position_limit
    sat = saturated(act, u_del)
    if structure.actuator == "first_order":
        d_surf = actuator_rate(act, u_del, surfaces)
        applied = surfaces
    else:
        applied = jnp.clip(u_del, -lim, lim)
        d_surf = jnp.zeros(3)
    return u_cmd, applied, d_surf, sat
