"""6-DOF rigid-body equations: body axes, flat earth, 3-2-1 Euler angles, full inertia tensor."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ..linalg3 import solve3
from .mass import G_FTPS2, MassProperties
from .state import GTMState


def gravity_body(euler: Array) -> Array:
    """(3,) gravitational acceleration in body axes, ft/s^2."""
    phi, theta = euler[0], euler[1]
    return G_FTPS2 * jnp.stack(
        [-jnp.sin(theta), jnp.sin(phi) * jnp.cos(theta), jnp.cos(phi) * jnp.cos(theta)]
    )


def euler_rates(pqr: Array, euler: Array) -> Array:
    """[phi_dot, theta_dot, psi_dot] from body rates (3-2-1)."""
    p, q, r = pqr
    phi, theta = euler[0], euler[1]
    sphi, cphi = jnp.sin(phi), jnp.cos(phi)
    return jnp.stack(
        [
            p + jnp.tan(theta) * (q * sphi + r * cphi),
            q * cphi - r * sphi,
            (q * sphi + r * cphi) / jnp.cos(theta),
        ]
    )


def body_to_ned(euler: Array) -> Array:
    """(3, 3) direction cosine matrix taking body-axis vectors to north-east-down."""
    phi, theta, psi = euler
    cf, sf, ct, st, cp, sp = (
        jnp.cos(phi),
        jnp.sin(phi),
        jnp.cos(theta),
        jnp.sin(theta),
        jnp.cos(psi),
        jnp.sin(psi),
    )
    return jnp.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


def rigid_body_derivative(
    state: GTMState, force: Array, moment: Array, mass: MassProperties
) -> GTMState:
    """Time derivative of the state for the body-axis external force (lbf, without gravity) and
    moment about the CG (ft lbf). The body frame's origin is the CG."""
    uvw, pqr = state.uvw, state.pqr
    uvw_dot = force / mass.mass + gravity_body(state.euler) - jnp.cross(pqr, uvw)
    inertia = mass.inertia
    pqr_dot = solve3(inertia, moment - jnp.cross(pqr, inertia @ pqr))
    return GTMState(
        uvw=uvw_dot,
        pqr=pqr_dot,
        euler=euler_rates(pqr, state.euler),
        position=body_to_ned(state.euler) @ uvw,
    )
