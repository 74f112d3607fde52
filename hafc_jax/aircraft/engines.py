"""The two JetCat engines of the T2: NASA's thrust polynomial, ram drag, mounting angles and the
gyroscopic moment of the spinning rotors (GTM_DesignSim's "Jetcat P70" and "Engine Alignment"
blocks; README in hafc_jax/data/gtm_t2)."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from .atmosphere import P_SL_PSF
from .tables import Airframe

# percent throttle handle -> percent reference rpm (NASA's cubic fit of the thrust table)
RPM_POLY = (3.3035538475e-5, -8.354385314499e-3, 1.191126728328792, 31.518959847101669)
THRUST_CUBIC = 1.4847593013e-5  # lbf per (percent rpm)^3
THRUST_CONSTANT = 0.412662356277121  # lbf

# NASA's equivalent rotor: a steel shaft 0.75 in across, 6.25 in long (15.2 slug/ft^3), spinning
# at rpm% * 123000/100 rpm. Its angular momentum per percent rpm, slug ft^2/s:
# (pi d^4 / 32) L rho (2 pi / 60) * 1230.
SHAFT_DIAMETER_FT = 0.75 / 12.0
SHAFT_LENGTH_FT = 6.25 / 12.0
SHAFT_DENSITY = 15.2  # slug/ft^3
RPM_PER_PERCENT = 123000.0 / 100.0
H_PER_PERCENT_RPM = (
    (jnp.pi * SHAFT_DIAMETER_FT**4 / 32.0)
    * SHAFT_LENGTH_FT
    * SHAFT_DENSITY
    * (2.0 * jnp.pi / 60.0)
    * RPM_PER_PERCENT
)


def engine_rpm_pct(throttle_pct: Array) -> Array:
    """Percent reference rpm per engine from the throttle handle (NASA's cubic)."""
    return jnp.polyval(jnp.asarray(RPM_POLY), throttle_pct)


def thrust_directions(frame: Airframe) -> Array:
    """(2, 3) unit thrust line per engine: [cos t cos s, sin s, -sin t cos s], t, s the second
    and third of NASA's angular offsets."""
    t = frame.engine_angles[:, 1]
    s = frame.engine_angles[:, 2]
    return jnp.stack([jnp.cos(t) * jnp.cos(s), jnp.sin(s), -jnp.sin(t) * jnp.cos(s)], -1)


def engine_thrust(throttle_pct: Array, pressure: Array, qbar: Array, frame: Airframe) -> Array:
    """(2,) thrust magnitude per engine, lbf (never negative)."""
    rpm = engine_rpm_pct(throttle_pct)
    gross = (pressure / P_SL_PSF) * (THRUST_CUBIC * rpm**3 + THRUST_CONSTANT)
    return jnp.maximum(0.0, gross - frame.ram_drag_coef * qbar * frame.wing_area)


def engine_force_moment(
    throttle_pct: Array, pressure: Array, qbar: Array, cg: Array, frame: Airframe
) -> tuple[Array, Array]:
    """Body-axis thrust force (3,) lbf and moment about the CG (3,) ft lbf, both engines.

    The thrust line of each engine is :func:`thrust_directions`. The moment is that of the thrust
    about the CG only; the rotors' gyroscopic moment is :func:`engine_gyroscopic_moment`
    (``dynamics.forces_and_moments`` adds both).
    """
    thrust = engine_thrust(throttle_pct, pressure, qbar, frame)  # (2,)
    forces = thrust[:, None] * thrust_directions(frame)  # (2, 3)
    moments = jnp.cross(frame.engine_position - cg[None, :], forces)
    return forces.sum(0), moments.sum(0)


def engine_angular_momentum(throttle_pct: Array, frame: Airframe) -> Array:
    """(3,) body-axis angular momentum of both rotors, slug ft^2/s: H = sum_k h_k d_k with
    h_k = H_PER_PERCENT_RPM * rpm%_k along engine k's thrust line d_k (NASA's sign: h > 0)."""
    h = H_PER_PERCENT_RPM * engine_rpm_pct(throttle_pct)  # (2,)
    return h @ thrust_directions(frame)


def engine_gyroscopic_moment(pqr: Array, throttle_pct: Array, frame: Airframe) -> Array:
    """(3,) ft lbf: NASA's engine gyroscopic moment M_gyro = omega x H, added to the moments.

    NASA's Engines block sums ``cross(pqr, H)`` (its "3D Vector Cross Product", A x B with
    A = [pb qb rb], B = H) with the thrust moments about the CG. (With the textbook
    I w' = M - w x (I w + H) this is a rotor spinning against the sign of h; we follow NASA.)
    """
    return jnp.cross(pqr, engine_angular_momentum(throttle_pct, frame))
