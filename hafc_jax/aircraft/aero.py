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

from .interp import Located, Table, interp, locate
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
    """(..., 3) -> (..., 6) with c3 at the positions idx, zeros elsewhere (no scatter)."""
    zero = jnp.zeros_like(c3[..., 0])
    parts = [zero] * 6
    for j, i in enumerate(idx):
        parts[i] = c3[..., j]
    return jnp.stack(parts, axis=-1)


def _aileron(aero, a, b, d_ail, alive, cells):
    # right aileron at (beta, d), left by mirror symmetry at (-beta, -d)
    la, lb, lmb = cells
    right = interp(aero.aileron, jnp.stack([a, b, d_ail]), located=(la, lb, None))
    left = interp(aero.aileron, jnp.stack([a, -b, -d_ail]), located=(la, lmb, None))
    return alive[1] * right + alive[0] * jnp.asarray(MIRROR) * left


def _rudder(aero, a, b, d_rud, alive, cells):
    # The table holds negative deflections only: a positive deflection is the mirror image.
    # s * d = -|d| with s held constant, so d/d(d) stays the table slope (no kink from |d| in the
    # lateral coefficients; CX, CZ, Cm keep the physical kink at d = 0).
    la, lb, lmb = cells
    s = jax.lax.stop_gradient(jnp.where(d_rud >= 0.0, -1.0, 1.0))
    l_sb = Located(*(jnp.where(s > 0.0, u, v) for u, v in zip(lb, lmb, strict=True)))  # s * b
    table = interp(aero.rudder, jnp.stack([a, s * b, s * d_rud]), located=(la, l_sb, None))
    table = table * jnp.where(jnp.asarray(LATERAL), s, 1.0)
    weights = alive[2] * jnp.asarray(RUDDER_UPPER) + alive[3] * jnp.asarray(RUDDER_LOWER)
    return weights * table


def _elevator_and_stabilizer(aero, a, b, d_ele, alive, cells):
    la, lb, _ = cells
    zero = jnp.zeros_like(a)
    l_stab = locate(aero.elevator.grids[2], zero)
    l_zero = locate(aero.elevator.grids[3], zero)
    e_d = interp(aero.elevator, jnp.stack([a, b, zero, d_ele]), located=(la, lb, l_stab, None))
    e_0 = interp(aero.elevator, jnp.stack([a, b, zero, zero]), located=(la, lb, l_stab, l_zero))
    de = e_d - e_0  # [CX, CZ, Cm]
    segments = alive[4:8]
    long_factor = 0.25 * jnp.sum(segments)
    arm = 0.25 * jnp.sum(segments * jnp.asarray(ELEVATOR_ARMS))
    lon = long_factor * de + alive[8] * e_0
    return jnp.stack([lon[0], zero, lon[1], arm * de[1], lon[2], -arm * de[0]])


def _clipped(cell: Located) -> Located:
    """The cell of a coordinate held inside the breakpoints, from the cell of the coordinate:
    the same cells, the weights held in [0, 1] (exactly what a lookup at the clipped point
    finds). Held by ``where``, not ``jnp.clip``: a weight of exactly 0 or 1 at an interior node
    keeps its full derivative (``clip``'s is 1/2 at a tie)."""

    def hold(t):
        return jnp.where(t < 0.0, 0.0, jnp.where(t > 1.0, 1.0, t))

    return Located(cell.i, hold(cell.t), cell.i_left, hold(cell.t_left))


def _clip_to(table: Table, point: Array) -> Array:
    lo = jnp.stack([g[0] for g in table.grids])
    hi = jnp.stack([g[-1] for g in table.grids])
    return jnp.clip(point, lo, hi)


def _rate_terms(aero, a, hats, l_roll_alpha):
    """(2, 3, 6): rate terms [extrapolated, clipped] for rates [p, q, r].

    Holding a lookup's point inside the breakpoints is the same as clipping the table, so both
    paths share one search per breakpoint vector."""
    out = []
    for table, hat, idx in (
        (aero.roll_rate, hats[0], LAT_IDX),
        (aero.pitch_rate, hats[1], LON_IDX),
        (aero.yaw_rate, hats[2], LAT_IDX),
    ):
        point = jnp.stack([a, hat])
        la = l_roll_alpha if table is aero.roll_rate else locate(table.grids[0], a)
        lh = locate(table.grids[1], hat)
        extrapolated = interp(table, point, located=(la, lh))
        clipped = interp(table, _clip_to(table, point), located=(_clipped(la), _clipped(lh)))
        out.append(_embed(jnp.stack([extrapolated, clipped]), idx))
    return jnp.stack(out, axis=1)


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

    # One search per breakpoint vector, shared by the tables on it (tables.py checks which
    # tables share their breakpoints when it loads them).
    alpha_grid, beta_grid = aero.basic.grids
    cells = (locate(alpha_grid, a), locate(beta_grid, b), locate(beta_grid, -b))
    c6 = interp(aero.basic, jnp.stack([a, b]), located=cells[:2])
    c6 = c6 + _aileron(aero, a, b, d_ail, alive, cells)
    c6 = c6 + _rudder(aero, a, b, d_rud, alive, cells)
    c6 = c6 + _elevator_and_stabilizer(aero, a, b, d_ele, alive, cells)

    # Rate terms: undamaged tables extrapolate; the damaged path clips them and scales each
    # rate's six-vector by ddscale, plus the side-force increments ddinc (CY only).
    l_roll_alpha = locate(aero.roll_rate.grids[0], a)  # also ddinc's breakpoints
    rates = _rate_terms(aero, a, rate_hats, l_roll_alpha)
    undamaged = rates[0].sum(0)
    l_dmg_alpha = locate(aero.damage_basic.grids[0], a, clip=True)  # also ddscale's
    scale = interp(aero.damage_rate_scale, a[None], (True,), (k,), (l_dmg_alpha,))  # (3, 6)
    increment = interp(aero.damage_rate_increment, a[None], index=(k,), located=(l_roll_alpha,))
    damaged = (scale * rates[1]).sum(0)
    zero = jnp.zeros_like(a)
    side_force = increment[:, 1] @ rate_hats
    damaged = damaged + jnp.stack([zero, side_force, zero, zero, zero, zero])
    rate_on = on * (k > 0)
    c6 = c6 + undamaged + rate_on * (damaged - undamaged)

    l_dmg_beta = locate(aero.damage_basic.grids[1], b, clip=True)
    located = (l_dmg_alpha, l_dmg_beta)
    dmg = interp(aero.damage_basic, jnp.stack([a, b]), (True, True), (k,), located)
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
