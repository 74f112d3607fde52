"""The GTM T2 model: data identities, mass properties, jit/vmap/grad, actuators, plant."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.aircraft import (
    Controls,
    GTMState,
    actuator_rate,
    default_actuator_params,
    load_gtm,
    mass_properties,
    state_derivative,
)
from hafc_jax.aircraft.engines import engine_thrust
from hafc_jax.aircraft.tables import DATA_DIR, load_airframe_json
from hafc_jax.plant.gtm import GTMPlant, GTMPlantParams

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def gtm():
    return load_gtm()


@pytest.fixture(scope="module")
def state():
    return GTMState(
        uvw=jnp.array([126.0, 2.0, 12.0]),
        pqr=jnp.array([0.1, -0.05, 0.02]),
        euler=jnp.array([0.05, 0.09, 0.3]),
        position=jnp.array([0.0, 0.0, -300.0]),
    )


@pytest.fixture(scope="module")
def controls():
    return Controls(jnp.array([-2.0, 1.0, 3.0]) * DEG, jnp.array([33.0, 34.0]))


@pytest.fixture(scope="module")
def deriv():
    return jax.jit(state_derivative)


def test_omitted_tables_are_zero_in_the_papers_configuration():
    with np.load(DATA_DIR / "aero_tables.npz") as npz:
        assert np.all(npz["dC6_spo.data"][:, :, 0, :] == 0)  # spoilers at 0 deg
        assert np.all(npz["dC3_lgr.data"][:, 0, :] == 0)  # gear up
        assert np.all(npz["dC3_sym.data"] == 0)
        i_what0 = int(np.flatnonzero(npz["dC6_w.what"] == 0)[0])
        assert np.all(npz["dC6_w.data"][:, i_what0] == 0)  # no rotary term at zero coning


def test_mass_properties_case_4_by_hand(gtm):
    frame = json.loads((DATA_DIR / "airframe.json").read_text())
    case = frame["damage_cases"]["4"]
    w = 57.75 - 0.81
    mp = mass_properties(gtm, 4, 1.0)
    assert float(mp.mass) == pytest.approx(w / 32.17405, rel=1e-12)
    cg = 57.75 * np.array(frame["cg_ft"]) / w + np.array(case["dcg_ft"])
    np.testing.assert_allclose(np.asarray(mp.cg), cg, rtol=1e-12)
    ixx = 1.221 + 0.001077 - 0.25821
    ixz = 0.274 - 0.00295
    ixy = 0.006 - 0.05998
    assert float(mp.inertia[0, 0]) == pytest.approx(ixx)
    assert float(mp.inertia[0, 2]) == pytest.approx(-ixz)
    assert float(mp.inertia[0, 1]) == pytest.approx(-ixy)
    nominal = mass_properties(gtm, 4, 0.0)  # before onset: the undamaged aircraft
    assert float(nominal.mass) == pytest.approx(57.75 / 32.17405)


def test_thrust_polynomial_fits_nasa_table(gtm):
    eng = load_airframe_json()["engines"]["thrust_table"]
    thr = jnp.asarray(eng["throttle_pct"], dtype=jnp.float64)
    t = engine_thrust(thr, jnp.asarray(2116.22), jnp.asarray(0.0), gtm.airframe)
    np.testing.assert_allclose(np.asarray(t), np.asarray(eng["thrust_lbf"]), rtol=2e-3)


def test_jit_equals_eager_rigid_body(state):
    # (jit == eager of the table lookups is in test_aircraft_interp.py; the full model's eager
    # run would only re-test the same primitives at the cost of compiling each one)
    from hafc_jax.aircraft.rigid_body import rigid_body_derivative

    mp = mass_properties(load_gtm(), 4, 1.0)
    f, m = jnp.array([1.0, -2.0, -50.0]), jnp.array([0.3, -0.2, 0.1])
    eager = rigid_body_derivative(state, f, m, mp)
    jitted = jax.jit(rigid_body_derivative)(state, f, m, mp)
    for a, b in zip(eager, jitted, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-13)


def test_gradients_finite(gtm, state, controls):
    def loss(surfaces):
        xd = state_derivative(gtm, state, Controls(surfaces, controls.throttle_pct), 4, 1.0)
        return jnp.sum(xd.pqr**2) + jnp.sum(xd.uvw**2)

    g = jax.jit(jax.grad(loss))(controls.surfaces)
    assert np.all(np.isfinite(np.asarray(g))) and np.any(np.asarray(g) != 0)


def test_damage_off_is_the_nominal_aircraft(gtm, state, controls, deriv):
    nominal = deriv(gtm, state, controls, 0, 0.0)
    for k in range(1, 7):
        off = deriv(gtm, state, controls, k, 0.0)
        for a, b in zip(nominal, off, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        on = deriv(gtm, state, controls, k, 1.0)
        assert not np.allclose(np.asarray(on.pqr), np.asarray(nominal.pqr))


def test_vmap_over_damage_case_equals_single(gtm, state, controls, deriv):
    cases = jnp.arange(7)
    batched = jax.jit(jax.vmap(state_derivative, in_axes=(None, None, None, 0, None)))(
        gtm, state, controls, cases, 1.0
    )
    for k in range(7):
        single = deriv(gtm, state, controls, k, 1.0)
        np.testing.assert_allclose(
            np.asarray(batched.pqr[k]), np.asarray(single.pqr), rtol=1e-12, atol=1e-14
        )


def test_left_aileron_removed_in_case_4(gtm, state, controls, deriv):
    # With the left aileron gone, roll response to aileron roughly halves.
    def roll_accel(k, ail):
        c = Controls(jnp.array([ail, 0.0, 0.0]), controls.throttle_pct)
        return float(deriv(gtm, state, c, k, 1.0).pqr[0])

    d0 = roll_accel(0, 5 * DEG) - roll_accel(0, -5 * DEG)
    d4 = roll_accel(4, 5 * DEG) - roll_accel(4, -5 * DEG)
    assert d0 < 0 and d4 < 0  # positive aileron rolls left
    assert 0.3 < d4 / d0 < 0.75


def test_actuator_limits():
    act = default_actuator_params()
    pos = jnp.zeros(3)
    small = actuator_rate(act, jnp.array([0.5, -0.5, 0.25]) * DEG, pos)
    np.testing.assert_allclose(np.asarray(small), np.array([0.5, -0.5, 0.25]) * DEG / 0.025)
    big = actuator_rate(act, jnp.array([90.0, -90.0, 0.0]) * DEG, pos)
    np.testing.assert_allclose(np.asarray(big[:2]), np.array([150.0, -150.0]) * DEG)
    at_limit = actuator_rate(act, jnp.array([90.0, 0.0, 0.0]) * DEG, jnp.array([20.0 * DEG, 0, 0]))
    assert float(at_limit[0]) == 0.0


def test_plant_measure(gtm, state, controls, deriv):
    plant = GTMPlant()
    params = GTMPlantParams(
        gtm=gtm,
        damage_case=jnp.asarray(4, jnp.int32),
        initial_state=state,
        speed_trim=jnp.asarray(120.0),
        alpha_trim=jnp.asarray(0.05),
        beta_trim=jnp.asarray(0.0),
        throttle_pct=controls.throttle_pct,
    )
    m = jax.jit(plant.measure)(params, state, controls.surfaces, 1.0)
    V = float(np.linalg.norm(np.asarray(state.uvw)))
    alpha = float(np.arctan2(12.0, 126.0))
    beta = float(np.arcsin(2.0 / V))
    np.testing.assert_allclose(np.asarray(m.x), [V - 120.0, alpha - 0.05, beta], rtol=1e-12)
    xd = deriv(gtm, state, controls, 4, 1.0)
    np.testing.assert_allclose(np.asarray(m.omega_dot), np.asarray(xd.pqr), rtol=1e-10)
    assert float(m.throttle) == pytest.approx(0.335)
    assert plant.init(params) is state


def test_vendored_readme_is_the_shared_data_readme():
    # hafc_jax/data/gtm_t2/README.md is a verbatim copy of the project's shared data README
    # (PROVENANCE.md); where the shared folder is present, the two must not drift apart.
    from pathlib import Path

    shared = Path(__file__).resolve().parents[2] / "shared" / "data" / "gtm_t2" / "README.md"
    if not shared.exists():
        pytest.skip("no shared data folder beside the checkout")
    assert (DATA_DIR / "README.md").read_text() == shared.read_text()
