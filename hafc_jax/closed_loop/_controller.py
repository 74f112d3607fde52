"""The controller of section II as one part of the loop: command, reference model (5), PI (6),
the direct adaptive signal (10), the revised model (11)-(13) and the dynamic inversion (3).

``output`` is algebraic (the controller's command at one evaluation); the controller's own
states (reference model, integrator) have their derivatives in ``Output``. The adaptive laws'
contributions (their direct increments and model revisions) come through ``_laws.py``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from .. import control
from ..aircraft.turbulence import dryden as make_dryden
from ..laws import Bases
from ..plant.base import Measurement
from . import _laws as laws
from ._params import Command, Params
from ._structure import Structure


class Constants(NamedTuple):
    """Numbers derived once per run from the Params (traced: gradients reach the gains)."""

    Pb: Array  # (6, 3) P b of Eq. (16)
    floor: Array  # absolute Tikhonov floor of the guarded inverse
    hf_cutoff: Array  # rad/s
    dryden: Any  # the gust filters (aircraft.turbulence.Dryden), None without turbulence


def constants(params: Params, structure: Structure) -> Constants:
    g = params.gains
    # Eq. (16)'s closed form for diagonal gains (checked against scipy in
    # tests/test_analysis_lyapunov.py), not the 36 x 36 numerical solve: no LAPACK call in the
    # compiled run, which on several host devices can hang (docs/design.md, Devices)
    P = control.pi_lyapunov_matrix(g.kp, g.ki)
    _, b = control.error_matrices(g.kp, g.ki)
    dryden = None  # built once a run, outside the step
    if structure.turbulence == "dryden":
        pp = params.plant  # the GTM's: its trim speed, altitude and the airframe's span
        altitude = -pp.initial_state.position[2]
        w20 = params.disturbance.turbulence_w20_kt
        dryden = make_dryden(pp.speed_trim, altitude, w20, pp.gtm.airframe.span)
    return Constants(
        Pb=P @ b,
        floor=g.inversion_floor * jnp.linalg.norm(params.model.Bs),
        hf_cutoff=params.monitor.hf_cutoff_factor * g.ref_a[1],
        dryden=dryden,
    )


def pilot_command(structure: Structure, cmd: Command, ref_a: Array, t: Array) -> Array:
    """The pilot command r (3,) at time t: a pitch doublet, or a three-axis multisine."""
    if structure.command == "doublet":
        q = control.doublet(
            t, cmd.doublet_start_s, cmd.doublet_half_period_s, cmd.doublet_amplitude
        )
        return jnp.stack([0.0 * q, q, 0.0 * q])
    freqs = cmd.multisine_freqs_hz
    k = freqs.shape[0]
    # a different frequency set per axis (scaled) and Schroeder-like phases: uncorrelated axes
    axis_scale = jnp.array([1.0, 1.37, 0.81])[:, None]
    f_axis = freqs[None, :] * axis_scale
    # pre-emphasis: each component reaches omega_m with the same amplitude (the reference
    # model (5) is a first-order low-pass of bandwidth a)
    a = ref_a[:, None]
    gain = jnp.sqrt(1.0 + (2.0 * jnp.pi * f_axis / a) ** 2)
    amps = cmd.multisine_amplitude[:, None] * gain / jnp.sqrt(k)
    phases = jnp.pi * jnp.arange(k)[None, :] ** 2 / k + jnp.arange(3)[:, None]
    return control.multisine(t, amps, f_axis, phases, cmd.multisine_start_s)


class Output(NamedTuple):
    """One evaluation of the controller."""

    omega_e: Array  # (3,) omega_m - omega
    ePb: Array  # (3,) e^T P b
    d_omega_m: Array  # (3,) reference model derivative
    bases: Bases  # beta_d (46,) (scaled), the indirect basis terms, x_scale
    nominal: tuple  # (A1*, A2*, B*) the inversion starts from
    u_d: Array  # (3,) direct adaptive signal
    u_cmd: Array  # (3,) surface command


def output(
    structure: Structure,
    params: Params,
    c: Constants,
    meas: Measurement,
    omega: Array,
    command: Array,
    z: Any,
    damage_on: Array,
    plant,
) -> Output:
    """Reference model and error -> PI -> bases -> revised model -> inversion (3), from the
    loop state ``z``'s reference model, integrator, law states and surfaces (``z``: the
    ``_loop.LoopState``, not imported: ``_loop`` imports this module)."""
    omega_m, integral, law_states, surfaces = z.omega_m, z.integral, z.laws, z.surfaces
    g = params.gains
    model = params.model
    d_omega_m = control.reference_model_derivative(g.ref_a, omega_m, command)
    omega_e = omega_m - omega
    e = jnp.concatenate([integral, omega_e])
    ePb = c.Pb.T @ e
    u_e = control.pi_output(g.kp, g.ki, omega_e, integral)

    # bases (beta_d's C3 uses the actual surfaces: no algebraic loop)
    beta_d = control.sigma_pi_basis(model.scales, meas, omega, surfaces)
    beta_d = g.direct_basis_gain * beta_d
    basis = structure.basis
    basis_values = basis.values(model.scales, meas.alpha, meas.beta, meas.rho, meas.V)
    x_scale = basis.x_scale(model.scales)

    # revised model (11)-(13) and dynamic inversion (3)
    if structure.inversion_model == "true":
        nominal = plant.true_model(params.plant, damage_on)
    else:
        nominal = (model.A1s, model.A2s, model.Bs)
    A1h, A2h, Bh = nominal
    bases = Bases(beta_d, basis_values, x_scale)
    revision = laws.model_revision(structure, law_states, bases)
    if revision is not None:
        dA1, dA2, dB = revision
        A1h, A2h, Bh = A1h + dA1, A2h + dA2, Bh + dB
    u_d = laws.direct_signal(structure, law_states, bases)
    omega_dot_d = d_omega_m + u_e - u_d
    u_cmd = control.dynamic_inversion(
        A1h, A2h, Bh, omega_dot_d, omega, meas.x, model.surfaces_trim, c.floor
    )
    return Output(
        omega_e=omega_e, ePb=ePb, d_omega_m=d_omega_m, bases=bases, nominal=nominal, u_d=u_d,
        u_cmd=u_cmd,
    )  # fmt: skip
