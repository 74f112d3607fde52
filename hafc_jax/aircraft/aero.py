"""NASA's aerodynamic build-up of the GTM T2 (README in hafc_jax/data/gtm_t2).

Body-axis coefficients C6 = [CX, CY, CZ, Cl, Cm, Cn] about the moment reference point (25% MAC):
basic airframe + ailerons + rudder (two segments) + elevator (four segments) + stabilizer
+ rate terms (+ damage increments and rate scaling). Angles enter the tables in degrees.

Left out, on purpose (each is identically zero in the paper's configuration, checked in
tests/test_aircraft_aero.py): flaps (0 deg), spoilers (0 deg: dC6_spo is zero there), landing gear
(up: dC3_lgr is zero there), dC3_sym (all zeros), and the rotary-balance term dC6_w. NASA blends
dC6_w by a coning-rate split of the body rates; the table is exactly zero at zero coning rate
(what = 0) and the damaged path carries no rotary term at all, so for a rate-controller study about
wings-level trim the forced-oscillation tables dC3_p, dC3_q, dC3_r alone model the rate damping.
Leaving dC6_w out keeps the undamaged and damaged paths consistent.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from .interp import Table, interp
from .mass import surfaces_alive
from .tables import GTMModel

MIRROR = (1.0, -1.0, 1.0, -1.0, 1.0, -1.0)  # left-side surface from the right-side table
RUDDER_UPPER = (0.5, 0.5, 0.5, 0.67, 0.67, 0.5)
RUDDER_LOWER = (0.5, 0.5, 0.5, 0.33, 0.33, 0.5)
LATERAL = (False, True, False, True, False, True)  # CY, Cl, Cn
ELEVATOR_ARMS = (-0.07, -0.03, 0.03, 0.07)  # LOB, LIB, RIB, ROB (fraction of span)
LON_IDX = (0, 2, 4)  # CX, CZ, Cm
LAT_IDX = (1, 3, 5)  # CY, Cl, Cn
# NASA normalises the rates with the airspeed in knots: 2 * 1.689 * tas_kt, tas_kt = 0.592487 V
# (ft/s), i.e. 2 V * 1.000711 (its two conversion constants are not exact reciprocals).
KNOTS_TO_FPS_NASA = 1.689
FPS_TO_KNOTS_NASA = 0.592487
RATE_NORMALISATION_FACTOR = KNOTS_TO_FPS_NASA * FPS_TO_KNOTS_NASA


def _embed(c3: Array, idx: tuple[int, int, int]) -> Array:
    return jnp.zeros(6, dtype=c3.dtype).at[jnp.asarray(idx)].set(c3)


def _aileron(aero, a, b, d_ail, alive):
    # right aileron at (beta, d), left by mirror symmetry at (-beta, -d): one batched lookup
    points = jnp.stack([jnp.stack([a, b, d_ail]), jnp.stack([a, -b, -d_ail])])
    right, left = jax.vmap(lambda p: interp(aero.aileron, p))(points)
    return alive[1] * right + alive[0] * jnp.asarray(MIRROR) * left


def _rudder(aero, a, b, d_rud, alive):
    # The table holds negative deflections only: a positive deflection is the mirror image.
    # s * d = -|d| with s held constant, so d/d(d) stays the table slope (no kink from |d| in the
    # lateral coefficients; CX, CZ, Cm keep the physical kink at d = 0).
    s = jax.lax.stop_gradient(jnp.where(d_rud >= 0.0, -1.0, 1.0))
    table = interp(aero.rudder, jnp.stack([a, s * b, s * d_rud]))
    table = table * jnp.where(jnp.asarray(LATERAL), s, 1.0)
    weights = alive[2] * jnp.asarray(RUDDER_UPPER) + alive[3] * jnp.asarray(RUDDER_LOWER)
    return weights * table


def _elevator_and_stabilizer(aero, a, b, d_ele, alive):
    zero = jnp.zeros_like(a)
    points = jnp.stack([jnp.stack([a, b, zero, d_ele]), jnp.stack([a, b, zero, zero])])
    e_d, e_0 = jax.vmap(lambda p: interp(aero.elevator, p))(points)  # [CX, CZ, Cm] each
    de = e_d - e_0
    segments = alive[4:8]
    long_factor = 0.25 * jnp.sum(segments)
    arm = 0.25 * jnp.sum(segments * jnp.asarray(ELEVATOR_ARMS))
    c6 = _embed(long_factor * de + alive[8] * e_0, LON_IDX)
    return c6.at[3].add(arm * de[1]).at[5].add(-arm * de[0])


def _clip_to(table: Table, point: Array) -> Array:
    lo = jnp.stack([g[0] for g in table.grids])
    hi = jnp.stack([g[-1] for g in table.grids])
    return jnp.clip(point, lo, hi)


def _rate_terms(aero, a, hats):
    """(2, 3, 6): rate terms [extrapolated, clipped] for rates [p, q, r].

    Holding a lookup's point inside the breakpoints is the same as clipping the table, so both
    paths share one batched lookup per table."""
    out = []
    for table, hat, idx in (
        (aero.roll_rate, hats[0], LAT_IDX),
        (aero.pitch_rate, hats[1], LON_IDX),
        (aero.yaw_rate, hats[2], LAT_IDX),
    ):
        point = jnp.stack([a, hat])
        both = jax.vmap(lambda p, t=table: interp(t, p))(jnp.stack([point, _clip_to(table, point)]))
        out.append(jax.vmap(lambda c, i=idx: _embed(c, i))(both))
    return jnp.stack(out, axis=1)


def _case_table(table: Table, k: Array) -> Table:
    return Table(table.grids, table.data[k])


def aero_coefficients(
    gtm: GTMModel,
    alpha: Array,
    beta: Array,
    rate_hats: Array,
    surfaces: Array,
    damage_case: Array,
    damage_on: Array,
) -> Array:
    """C6 = [CX, CY, CZ, Cl, Cm, Cn] about the moment reference point.

    alpha, beta: rad. rate_hats: (3,) [p b/2V', q cbar/2V', r b/2V'] (V' = V *
    RATE_NORMALISATION_FACTOR, NASA's knot round trip; see aero_force_moment). surfaces: (3,) rad
    [aileron, elevator, rudder]; aileron positive = right aileron trailing edge down, left up.
    damage_case: int 0..6; damage_on: float in [0, 1].
    """
    aero = gtm.aero
    a, b = jnp.rad2deg(alpha), jnp.rad2deg(beta)
    d_ail, d_ele, d_rud = jnp.rad2deg(surfaces)
    k = jnp.asarray(damage_case, dtype=jnp.int32)
    on = jnp.asarray(damage_on, dtype=a.dtype)
    alive = surfaces_alive(gtm, k, on)

    c6 = interp(aero.basic, jnp.stack([a, b]))
    c6 = c6 + _aileron(aero, a, b, d_ail, alive)
    c6 = c6 + _rudder(aero, a, b, d_rud, alive)
    c6 = c6 + _elevator_and_stabilizer(aero, a, b, d_ele, alive)

    # Rate terms: undamaged tables extrapolate; the damaged path clips them and scales each
    # rate's six-vector by ddscale, plus the side-force increments ddinc (CY only).
    rates = _rate_terms(aero, a, rate_hats)
    undamaged = rates[0].sum(0)
    scale = interp(_case_table(aero.damage_rate_scale, k), a[None], (True,))  # (3, 6)
    increment = interp(_case_table(aero.damage_rate_increment, k), a[None])  # (3, 6)
    damaged = (scale * rates[1]).sum(0)
    damaged = damaged.at[1].add(increment[:, 1] @ rate_hats)
    rate_on = on * (k > 0)
    c6 = c6 + undamaged + rate_on * (damaged - undamaged)

    dmg = interp(_case_table(aero.damage_basic, k), jnp.stack([a, b]), (True, True))
    return c6 + on * dmg


def aero_force_moment(
    gtm: GTMModel,
    alpha: Array,
    beta: Array,
    V: Array,
    qbar: Array,
    pqr: Array,
    surfaces: Array,
    cg: Array,
    damage_case: Array,
    damage_on: Array,
) -> tuple[Array, Array]:
    """Body-axis aerodynamic force (3,) lbf and moment about the CG (3,) ft lbf.

    Rate hats as NASA forms them: p_hat = p b / (2 * 1.689 * tas_kt), tas_kt = 0.592487 V,
    i.e. p b / (2 V * 1.000711), likewise q_hat (cbar) and r_hat (b)."""
    frame = gtm.airframe
    lengths = jnp.stack([frame.span, frame.chord, frame.span])
    rate_hats = pqr * lengths / (2.0 * RATE_NORMALISATION_FACTOR * V)
    c6 = aero_coefficients(gtm, alpha, beta, rate_hats, surfaces, damage_case, damage_on)
    qs = qbar * frame.wing_area
    force = qs * c6[:3]
    moment_ref = qs * lengths * c6[3:]
    return force, moment_ref + jnp.cross(frame.moment_reference - cg, force)
