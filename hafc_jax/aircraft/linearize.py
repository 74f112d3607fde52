"""Linearisation of the GTM T2 about a trim with ``jax.jacfwd``.

States s = [V (ft/s), alpha, beta (rad), p, q, r (rad/s), phi, theta (rad)]; inputs the surfaces
[aileron, elevator, rudder] in rad; throttle, heading and altitude held at the trim. The state
derivative is mapped from d/dt[u v w] to d/dt[V alpha beta] exactly, so at the trim (where
d/dt[u v w] = 0) the Jacobian equals NASA's ``linmodel(..., vabflag=1)`` transformation
C A C^-1 of the body-velocity model.

Breakpoints: at trim beta = 0 and p = q = r = 0 sit exactly on table breakpoints. The table
interpolation defines its derivative there as the mean of the two adjacent cell slopes (the
symmetric derivative, see interp.py), so the linear model does not depend on which cell a lookup
happens to pick.

``linearize_batch`` linearises a batch of trims (``trim_batch``'s result) in one compiled call.

NASA-form blocks (as ``linmodel`` prints them): longitudinal states [V, alpha, q, theta] with the
elevator input per degree; lateral states [beta, p, r, phi] with aileron and rudder per degree.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ._one_shot import ONE_SHOT_COMPILER_OPTIONS
from .dynamics import state_derivative
from .state import Controls, GTMState, body_velocity
from .tables import GTMModel
from .trim import Trim

STATE_NAMES = ("V", "alpha", "beta", "p", "q", "r", "phi", "theta")
LON = (0, 1, 4, 7)  # V, alpha, q, theta
LAT = (2, 3, 5, 6)  # beta, p, r, phi
DEG = np.pi / 180.0


class LinearModel(NamedTuple):
    A: Array  # (8, 8) per STATE_NAMES
    B: Array  # (8, 3) per rad of [aileron, elevator, rudder]
    A1: Array  # (3, 3) d omega_dot / d omega
    A2: Array  # (3, 3) d omega_dot / d [V, alpha, beta]
    B_omega: Array  # (3, 3) d omega_dot / d delta, per rad (Eq. (1)'s B)
    lon_A: Array  # (4, 4) [V, alpha, q, theta]
    lon_B: Array  # (4, 1) per degree of elevator
    lat_A: Array  # (4, 4) [beta, p, r, phi]
    lat_B: Array  # (4, 2) per degree of [aileron, rudder]


def reduced_derivative(
    gtm: GTMModel,
    s: Array,
    surfaces: Array,
    reference: Trim,
    damage_case: Array,
    damage_on: Array,
) -> Array:
    """d/dt of the 8-state vector s at surfaces (rad); the rest of the state from ``reference``."""
    V, alpha, beta, p, q, r, phi, theta = s
    uvw = body_velocity(V, alpha, beta)
    state = GTMState(
        uvw=uvw,
        pqr=jnp.stack([p, q, r]),
        euler=jnp.stack([phi, theta, reference.state.euler[2]]),
        position=reference.state.position,
    )
    xdot = state_derivative(
        gtm, state, Controls(surfaces, reference.controls.throttle_pct), damage_case, damage_on
    )
    return jnp.concatenate([air_rates(V, uvw, xdot.uvw), xdot.pqr, xdot.euler[:2]])


def air_rates(V: Array, uvw: Array, uvw_dot: Array) -> Array:
    """d/dt [V, alpha, beta] from the airspeed V = |uvw|, the body velocity and its derivative
    (exact)."""
    u, v, w = uvw
    ud, vd, wd = uvw_dot
    V_dot = (u * ud + v * vd + w * wd) / V
    alpha_dot = (u * wd - w * ud) / (u * u + w * w)
    beta_dot = (V * vd - v * V_dot) / (V * jnp.sqrt(u * u + w * w))
    return jnp.stack([V_dot, alpha_dot, beta_dot])


def trim_vector(tr: Trim) -> Array:
    """The 8-state vector [V alpha beta p q r phi theta] of a trim."""
    return jnp.concatenate(
        [jnp.stack([tr.tas, tr.alpha, tr.beta]), tr.state.pqr, jnp.stack([tr.phi, tr.theta])]
    )


def linearize(
    gtm: GTMModel, tr: Trim, damage_case: Array | None = None, damage_on: Array | None = None
) -> LinearModel:
    """Jacobians of the 8-state model about the trim ``tr`` (jitted; one compilation serves all).

    damage_case defaults to the case the trim was made for; damage_on to 1 for a damaged case
    (0 for case 0). Linearising the *nominal* aircraft about a damaged trim is
    ``linearize(gtm, tr, 0, 0.0)``.
    """
    k = tr.damage_case if damage_case is None else damage_case
    k = jnp.asarray(k, dtype=jnp.int32)
    on = (k > 0).astype(jnp.float64) if damage_on is None else damage_on
    return _linearize(gtm, tr, k, jnp.asarray(on, dtype=jnp.float64))


def _linearize_one(gtm: GTMModel, tr: Trim, k: Array, on: Array) -> LinearModel:
    s0 = trim_vector(tr)
    u0 = tr.controls.surfaces
    A, B = jax.jacfwd(lambda s, u: reduced_derivative(gtm, s, u, tr, k, on), argnums=(0, 1))(s0, u0)
    lon, lat = np.array(LON), np.array(LAT)
    return LinearModel(
        A=A,
        B=B,
        A1=A[3:6, 3:6],
        A2=A[3:6, 0:3],
        B_omega=B[3:6],
        lon_A=A[np.ix_(lon, lon)],
        lon_B=B[lon][:, 1:2] * DEG,
        lat_A=A[np.ix_(lat, lat)],
        lat_B=B[lat][:, [0, 2]] * DEG,
    )


def linearize_batch(
    gtm: GTMModel, trims: Trim, damage_case: Array | None = None, damage_on: Array | None = None
) -> LinearModel:
    """:func:`linearize` of every row of a batch of trims (every leaf with a leading axis N, as
    ``trim_batch`` returns them), in one compiled call; the result's leaves gain the axis N.

    damage_case and damage_on default per row as in :func:`linearize` (each trim's own case,
    damage on for a damaged case); either may be given as a scalar or an (N,) array. A row whose
    trim did not converge is linearised all the same (check ``trims.converged``).
    """
    k = trims.damage_case if damage_case is None else damage_case
    k = jnp.broadcast_to(jnp.asarray(k, dtype=jnp.int32), trims.damage_case.shape)
    on = (k > 0).astype(jnp.float64) if damage_on is None else damage_on
    on = jnp.broadcast_to(jnp.asarray(on, dtype=jnp.float64), k.shape)
    return _linearize_batch(gtm, trims, k, on)


_linearize = jax.jit(_linearize_one, compiler_options=ONE_SHOT_COMPILER_OPTIONS)
# unjitted, for use inside a trace (as trim.trim_traced): (gtm, trim, damage_case, damage_on)
linearize_traced = _linearize_one
_linearize_batch = jax.jit(
    jax.vmap(_linearize_one, in_axes=(None, 0, 0, 0)), compiler_options=ONE_SHOT_COMPILER_OPTIONS
)
