"""The aero build-up against an independent NumPy/SciPy implementation of the data README's
recipe (hafc_jax/data/gtm_t2/README.md, "Coefficient build-up"), read straight from the vendored
tables: scipy's RegularGridInterpolator (linear, extrapolating; clipping by holding the point
inside the breakpoints) and the removed surfaces from airframe.json, so nothing of the
package's interpolation, table loading or damage masks is shared with the reference.

Random alpha, beta, rate hats and surfaces over cases 0, 1, 2, 4, 5, 6, well beyond the
breakpoints (extrapolation of the undamaged tables, clipping of the damage and damaged-path rate
tables). Also the terms aero.py leaves out, checked to be zero in the paper's configuration.

Then the whole force and moment about the CG at random states ("Mass, engines, equations of
motion"): air data and the 1976 atmosphere, NASA's knot factor in the rate hats
(2 * 1.689 * tas_kt, tas_kt = 0.592487 V), the coefficients above, mass and CG of the case from
airframe.json, the engines' thrust polynomial, ram drag, thrust lines and the gyroscopic moment
omega x H, all written here from the README's formulas.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

import hafc_jax
from hafc_jax.aircraft import Controls, GTMState, forces_and_moments, load_gtm
from hafc_jax.aircraft.aero import aero_coefficients

DATA = Path(hafc_jax.__file__).resolve().parent / "data" / "gtm_t2"
SEGMENTS = {  # README: surface segments, by their names in airframe.json's surfaces_removed
    "aileron_left": 0,
    "aileron_right": 1,
    "rudder_upper": 2,
    "rudder_lower": 3,
    "elevator_left_outboard": 4,
    "elevator_left_inboard": 5,
    "elevator_right_inboard": 6,
    "elevator_right_outboard": 7,
    "stabilizer": 8,
}
MIRROR = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
RUDDER_UPPER = np.array([0.5, 0.5, 0.5, 0.67, 0.67, 0.5])
RUDDER_LOWER = np.array([0.5, 0.5, 0.5, 0.33, 0.33, 0.5])
ARMS = (-0.07, -0.03, 0.03, 0.07)  # LOB, LIB, RIB, ROB
RATE_TABLES = (
    ("dC3_p", "phat", [1, 3, 5]),
    ("dC3_q", "qhat", [0, 2, 4]),
    ("dC3_r", "rhat", [1, 3, 5]),
)


@functools.cache
def _npz():
    with np.load(DATA / "aero_tables.npz") as z:
        return {k: z[k] for k in z.files}


def _alive(case: int) -> np.ndarray:
    alive = np.ones(len(SEGMENTS))
    if case:
        cases = json.loads((DATA / "airframe.json").read_text())["damage_cases"]
        for name in cases[str(case)]["surfaces_removed"]:
            if name in SEGMENTS:  # flaps: at 0 deg, no effect
                alive[SEGMENTS[name]] = 0.0
    return alive


@functools.cache
def _table(name, axes, data_key=None, index=()):
    """f(points (n, d), clip=None) for table ``name`` over breakpoints ``axes``; ``index``
    selects trailing dimensions of the data first (the damage case, the rate)."""
    z = _npz()
    grids = [z[f"{name}.{a}"] for a in axes]
    data = z[data_key or f"{name}.data"]
    for pos, i in index:
        data = np.take(data, i, axis=pos)
    rgi = RegularGridInterpolator(grids, data, method="linear", bounds_error=False, fill_value=None)

    def call(points, clip=None):
        p = np.array(points, np.float64)
        for d, c in enumerate(clip or ()):
            if c:
                p[:, d] = np.clip(p[:, d], grids[d][0], grids[d][-1])
        return rgi(p)

    return call


def reference(alpha, beta, hats, surfaces, case):
    """C6 (n, 6) by the README's recipe; angles in rad, hats (n, 3), surfaces (n, 3) rad."""
    a, b = np.rad2deg(alpha), np.rad2deg(beta)
    d_ail, d_ele, d_rud = np.rad2deg(surfaces).T
    n = a.size
    alive = _alive(case)
    ab = np.stack([a, b], 1)
    c = _table("C6_bas", ("alpha", "beta"))(ab)
    ail = _table("dC6_ail", ("alpha", "beta", "ail"))
    c += alive[1] * ail(np.stack([a, b, d_ail], 1))
    c += alive[0] * MIRROR * ail(np.stack([a, -b, -d_ail], 1))
    s = np.where(d_rud >= 0, -1.0, 1.0)
    rud = _table("dC6_rud", ("alpha", "beta", "rud"))(np.stack([a, s * b, -np.abs(d_rud)], 1))
    rud[:, [1, 3, 5]] *= s[:, None]
    c += (alive[2] * RUDDER_UPPER + alive[3] * RUDDER_LOWER) * rud
    ele = _table("dC3_ele", ("alpha", "beta", "stab", "elev"))
    e0 = ele(np.stack([a, b, np.zeros(n), np.zeros(n)], 1))
    ed = ele(np.stack([a, b, np.zeros(n), d_ele], 1))
    for j, arm in enumerate(ARMS):
        ck = alive[4 + j] * 0.25 * (ed - e0)  # [CX, CZ, Cm] of segment j
        c[:, [0, 2, 4]] += ck
        c[:, 3] += arm * ck[:, 1]
        c[:, 5] -= arm * ck[:, 0]
    c[:, [0, 2, 4]] += alive[8] * e0
    for j, (name, hat, idx) in enumerate(RATE_TABLES):
        damaged = case > 0
        six = np.zeros((n, 6))
        pts = np.stack([a, hats[:, j]], 1)
        six[:, idx] = _table(name, ("alpha", hat))(pts, clip=(True, True) if damaged else None)
        if damaged:
            k = case - 1
            key = "dC6_damage.ddscale"
            scale = _table(key, ("alpha",), f"{key}.data", ((1, k), (1, j)))(a[:, None], (True,))
            key = "dC6_damage.ddinc"
            inc = _table(key, ("alpha",), f"{key}.data", ((1, k), (1, j)))(a[:, None])
            six = six * scale
            six[:, 1] += inc[:, 1] * hats[:, j]
        c += six
    if case > 0:
        key = "dC6_damage.bas"
        dmg = _table(key, ("alpha", "beta"), f"{key}.data", ((2, case - 1),))
        c += dmg(ab, (True, True))
    return c


@functools.cache
def _package():
    gtm = load_gtm()
    one = lambda a, b, h, s, k, on: aero_coefficients(gtm, a, b, h, s, k, on)  # noqa: E731
    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, None, None)))


def _points(seed: int, n: int = 64):
    """Random points, many beyond the breakpoints: alpha -5..85 deg (basic tables; damage
    tables end at 40, dC3_q at 50), beta -45..45 (damage tables +-20), p/r hats +-0.11,
    q hat +-0.0075, aileron +-30, elevator -30..20, rudder -45..45 deg."""
    rng = np.random.default_rng(seed)
    alpha = np.deg2rad(rng.uniform(-12.0, 95.0, n))
    beta = np.deg2rad(rng.uniform(-55.0, 55.0, n))
    hats = rng.uniform(-1.0, 1.0, (n, 3)) * [0.3, 0.02, 0.3]
    surfaces = np.deg2rad(rng.uniform(-1.0, 1.0, (n, 3)) * [35.0, 35.0, 50.0])
    # a few points exactly at the trim-like corner (beta, rates on breakpoints)
    alpha[:4], beta[:4], hats[:4] = np.deg2rad([3.0, 5.5, 0.0, 40.0]), 0.0, 0.0
    return alpha, beta, hats, surfaces


@pytest.mark.parametrize("case", [0, 1, 2, 4, 5, 6])
def test_build_up_matches_the_readme_recipe(case):
    alpha, beta, hats, surfaces = _points(100 + case)
    ref = reference(alpha, beta, hats, surfaces, case)
    got = np.asarray(_package()(alpha, beta, hats, surfaces, case, 1.0))
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_points_reach_beyond_every_table():
    # the random points do exercise extrapolation and clipping (else the test above is weak)
    z = _npz()
    alpha, beta, hats, surfaces = _points(104)
    alpha, beta, surfaces = np.rad2deg(alpha), np.rad2deg(beta), np.rad2deg(surfaces)
    assert alpha.max() > z["C6_bas.alpha"][-1] and alpha.min() < z["C6_bas.alpha"][0]
    assert (alpha > z["dC6_damage.bas.alpha"][-1]).sum() > 10
    assert np.abs(beta).max() > z["C6_bas.beta"][-1]
    assert (np.abs(beta) > z["dC6_damage.bas.beta"][-1]).sum() > 10
    for k, (name, hat, _) in enumerate(RATE_TABLES):
        assert (np.abs(hats[:, k]) > z[f"{name}.{hat}"][-1]).sum() > 10
    assert np.abs(surfaces[:, 0]).max() > z["dC6_ail.ail"][-1]
    assert (
        surfaces[:, 1].min() < z["dC3_ele.elev"][0] and surfaces[:, 1].max() > z["dC3_ele.elev"][-1]
    )
    assert np.abs(surfaces[:, 2]).max() > -z["dC6_rud.rud"][0]


@pytest.mark.parametrize("case", [4, 6])
def test_damage_on_blends_linearly_from_the_nominal_aircraft(case):
    alpha, beta, hats, surfaces = _points(7, 16)
    nominal = reference(alpha, beta, hats, surfaces, 0)
    damaged = reference(alpha, beta, hats, surfaces, case)
    f = _package()
    np.testing.assert_allclose(
        np.asarray(f(alpha, beta, hats, surfaces, case, 0.0)), nominal, rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(
        np.asarray(f(alpha, beta, hats, surfaces, case, 0.25)),
        0.75 * nominal + 0.25 * damaged,
        rtol=1e-12,
        atol=1e-12,
    )


def test_terms_left_out_are_zero_in_the_papers_configuration():
    # aero.py's docstring: flaps at 0 deg, spoilers at 0 deg, gear up, dC3_sym, and the
    # rotary-balance term at zero coning rate contribute nothing.
    z = _npz()
    spo0 = int(np.flatnonzero(z["dC6_spo.spo"] == 0.0)[0])
    assert not np.any(z["dC6_spo.data"][:, :, spo0])
    assert not np.any(z["dC3_lgr.data"][:, 0])  # gear up
    assert np.any(z["dC3_lgr.data"][:, 1])  # (gear down is not zero: the index is the gear)
    assert not np.any(z["dC3_sym.data"])
    w0 = int(np.flatnonzero(z["dC6_w.what"] == 0.0)[0])
    assert not np.any(z["dC6_w.data"][:, w0])
    # (flaps.flapXXX are per-degree six-vectors: zero at 0 deg by construction)


def test_reference_reproduces_a_hand_computed_basic_coefficient():
    # guard on the reference itself: on a breakpoint the basic table is its entry
    z = _npz()
    i, j = 5, 13
    a, b = z["C6_bas.alpha"][i], z["C6_bas.beta"][j]
    got = _table("C6_bas", ("alpha", "beta"))(np.array([[a, b]]))[0]
    np.testing.assert_array_equal(got, z["C6_bas.data"][i, j])


# ---- whole force and moment about the CG (README: "Mass, engines, equations of motion") ----

G = 32.17405
RPM_POLY = [3.3035538475e-5, -8.354385314499e-3, 1.191126728328792, 31.518959847101669]
KNOT_FACTOR = 1.689 * 0.592487  # NASA's 2 * 1.689 * tas_kt with tas_kt = 0.592487 V
H_PER_RPM_PCT = (np.pi * (0.75 / 12) ** 4 / 32) * (6.25 / 12) * 15.2 * (2 * np.pi / 60) * 1230


def _frame():
    return json.loads((DATA / "airframe.json").read_text())


def _cg(case: int) -> np.ndarray:
    f = _frame()
    cg0 = np.asarray(f["cg_ft"])
    if case == 0:
        return cg0
    c = f["damage_cases"][str(case)]
    w = f["weight_lbf"] + c["dweight_lbf"]
    return f["weight_lbf"] * cg0 / w + np.asarray(c["dcg_ft"])


def _thrust_lines() -> np.ndarray:
    eng = _frame()["engines"]
    lines = []
    for side in ("left", "right"):
        _, t, s = np.deg2rad(eng[f"{side}_angles_deg"])
        lines.append([np.cos(t) * np.cos(s), np.sin(s), -np.sin(t) * np.cos(s)])
    return np.array(lines)


def reference_force_moment(uvw, pqr, altitude, surfaces, throttle, case, knots=True, gyro=True):
    """(force (n, 3), moment (n, 3)) about the CG, lbf and ft lbf, by the README."""
    f = _frame()
    u, v, w = uvw.T
    V = np.sqrt(u * u + v * v + w * w)
    alpha, beta = np.arctan2(w, u), np.arcsin(v / V)
    temp = 518.67 - 0.0035662 * altitude
    pressure = 2116.22 * (temp / 518.67) ** 5.2559
    rho = pressure / (1716.559 * temp)
    qbar = 0.5 * rho * V * V
    b, c, area = f["span_ft"], f["mean_chord_ft"], f["wing_area_ft2"]
    denominator = 2.0 * (KNOT_FACTOR if knots else 1.0) * V
    hats = pqr * np.array([b, c, b]) / denominator[:, None]
    c6 = reference(alpha, beta, hats, surfaces, case)
    force = (qbar * area)[:, None] * c6[:, :3]
    cg = _cg(case)
    arm = np.asarray(f["moment_reference_ft"]) - cg
    moment = (qbar * area)[:, None] * np.array([b, c, b]) * c6[:, 3:] + np.cross(arm, force)
    eng = f["engines"]
    lines = _thrust_lines()
    for k, side in enumerate(("left", "right")):
        rpm = np.polyval(RPM_POLY, throttle[:, k])
        thrust = (pressure / 2116.22) * (1.4847593013e-5 * rpm**3 + 0.412662356277121)
        thrust = np.maximum(0.0, thrust - eng["ram_drag_coef"] * qbar * area)
        fk = thrust[:, None] * lines[k]
        force = force + fk
        moment = moment + np.cross(np.asarray(eng[f"{side}_position_ft"]) - cg, fk)
        if gyro:
            h = (H_PER_RPM_PCT * rpm)[:, None] * lines[k]
            moment = moment + np.cross(pqr, h)
    return force, moment


@functools.cache
def _package_force_moment():
    gtm = load_gtm()

    def one(uvw, pqr, alt, surfaces, throttle, k, on):
        state = GTMState(uvw, pqr, jnp.array([0.1, 0.05, 0.0]), jnp.stack([0.0, 0.0, -alt]))
        fm = forces_and_moments(gtm, state, Controls(surfaces, throttle), k, on)
        return fm.force, fm.moment

    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, 0, None, None)))


def _states(seed: int, n: int = 48):
    """Random flight states around the envelope: 60..160 ft/s, alpha -5..20 deg, beta +-10 deg,
    rates up to 1.5 rad/s, 0..5000 ft, surfaces +-20 deg, throttle 10..90% per engine."""
    rng = np.random.default_rng(seed)
    V = rng.uniform(60.0, 160.0, n)
    alpha, beta = np.deg2rad(rng.uniform(-5, 20, n)), np.deg2rad(rng.uniform(-10, 10, n))
    uvw = V[:, None] * np.stack(
        [np.cos(alpha) * np.cos(beta), np.sin(beta), np.sin(alpha) * np.cos(beta)], 1
    )
    pqr = rng.uniform(-1.5, 1.5, (n, 3))
    altitude = rng.uniform(0.0, 5000.0, n)
    surfaces = np.deg2rad(rng.uniform(-20.0, 20.0, (n, 3)))
    throttle = rng.uniform(10.0, 90.0, (n, 2))
    return uvw, pqr, altitude, surfaces, throttle


@pytest.mark.parametrize("case", [0, 4])
def test_force_and_moment_match_the_readme(case):
    args = _states(200 + case)
    force_ref, moment_ref = reference_force_moment(*args, case)
    force, moment = (np.asarray(x) for x in _package_force_moment()(*args, case, float(case > 0)))
    np.testing.assert_allclose(force, force_ref, rtol=1e-11, atol=1e-10)
    np.testing.assert_allclose(moment, moment_ref, rtol=1e-11, atol=1e-10)
    # the test can tell: without the gyroscopic moment or without the knot factor the reference
    # is off by far more than the tolerance above
    for drop in ({"gyro": False}, {"knots": False}):
        _, m = reference_force_moment(*args, case, **drop)
        assert np.max(np.abs(m - moment)) > 1e-4, drop


def test_engine_angular_momentum_by_hand():
    # README: h = (pi (0.75/12)^4 / 32) (6.25/12) 15.2 (2 pi/60) rpm% 1230, about 0.106 slug
    # ft^2/s per engine near trim; at the 75 kt trim throttle (33.07%) rpm% = 62.96.
    rpm = np.polyval(RPM_POLY, 33.07)
    assert rpm == pytest.approx(62.96, abs=0.01)
    assert H_PER_RPM_PCT * rpm == pytest.approx(0.0961, abs=1e-4)
    assert H_PER_RPM_PCT * np.polyval(RPM_POLY, 42.2) == pytest.approx(0.1059, abs=1e-4)
    # omega x H at pure yaw rate r: pitching moment r * H_x, rolling moment -r * H_y (small)
    args = _states(3, 2)
    uvw, _, altitude, surfaces, throttle = args
    r = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5]])
    _, with_gyro = reference_force_moment(uvw, r, altitude, surfaces, throttle, 0)
    _, without = reference_force_moment(uvw, r, altitude, surfaces, throttle, 0, gyro=False)
    lines = _thrust_lines()
    hx = sum(H_PER_RPM_PCT * np.polyval(RPM_POLY, throttle[:, k]) * lines[k, 0] for k in (0, 1))
    np.testing.assert_allclose((with_gyro - without)[:, 1], 0.5 * hx, rtol=1e-12)
