"""The SQP step of the tuner (hafc_jax/tuning/sqp.py) against closed forms on linear models (no
simulation): a free descent fills the trust radius, a blocking linear constraint is landed on
exactly (at its backoff) with the multiplier of the KKT conditions, the step slides along an
active constraint, a box bound at which the descent points outward holds, and the trust region
accepts / rejects by the exact-penalty merit."""

import numpy as np
import pytest

from hafc_jax.tuning.sqp import TrustState, merit, qp_step

B = 1e-3  # backoff


def test_free_descent_fills_the_trust_radius():
    # the first model (no curvature yet): (|df|/radius) I, its Newton step the radius long
    d, nu, pred = qp_step(np.array([3.0, 4.0]), np.array([-0.5]), np.array([[1.0, 0.0]]),
                          np.array([0.5, 0.5]), 0.1, B)  # fmt: skip
    np.testing.assert_allclose(d, [-0.06, -0.08], rtol=1e-12)
    assert nu[0] == 0.0
    assert pred == pytest.approx(0.5 * 5.0 * 0.1)  # -(df.d + d.H.d/2)
    # with a curvature: the Newton step -H^-1 df, inside the radius
    h = np.diag([30.0, 40.0])
    d, _, _ = qp_step(np.array([3.0, 4.0]), np.array([-0.5]), np.array([[1.0, 0.0]]),
                      np.array([0.5, 0.5]), 0.5, B, h)  # fmt: skip
    np.testing.assert_allclose(d, [-0.1, -0.1], rtol=1e-12)


def test_blocking_constraint_is_landed_on_with_its_kkt_multiplier():
    # min u0 s.t. g = 0.5 - u0 <= 0 (u0 >= 0.5), from u0 = 0.6: the step ends at g = -backoff
    u = np.array([0.6, 0.5])
    g = np.array([0.5 - u[0]])
    dg = np.array([[-1.0, 0.0]])
    d, nu, _ = qp_step(np.array([2.0, 0.0]), g, dg, u, 0.2, B, 1e-9 * np.eye(2))
    np.testing.assert_allclose(u + d, [0.5 + B, 0.5], atol=1e-14)
    assert nu[0] == pytest.approx(2.0)  # df + H d + nu dg = 0, H ~ 0


def test_step_slides_along_an_active_constraint():
    # min u0 + u1 + 5 u1^2 (H = diag(1, 10)) s.t. u0 >= 0.5, at the boundary: u0 goes to its
    # backoff, u1 takes the model's Newton step along the boundary, -(1 + 10 * 0)/10
    u = np.array([0.5, 0.5])
    h = np.diag([1.0, 10.0])
    d, nu, _ = qp_step(np.array([1.0, 1.0]), np.array([0.0]), np.array([[-1.0, 0.0]]), u, 0.5,
                       B, h)  # fmt: skip
    np.testing.assert_allclose(d, [B, -0.1], atol=1e-14)
    assert nu[0] == pytest.approx(1.0 + B)  # df + H d + nu dg = 0 in u0
    # a radius shorter than that step: cut along the boundary to the radius
    d, _, _ = qp_step(np.array([1.0, 1.0]), np.array([0.0]), np.array([[-1.0, 0.0]]), u, 0.05,
                      B, h)  # fmt: skip
    assert d[0] == pytest.approx(B)
    assert np.linalg.norm(d) == pytest.approx(0.05)


def test_box_bound_holds_and_an_infinite_margin_is_no_constraint():
    # descent points out of the box in u1 (at 0): only u0 moves; g = -inf (no crossover)
    d, nu, _ = qp_step(np.array([1.0, 1.0]), np.array([-np.inf]), np.array([[np.nan, np.nan]]),
                       np.array([0.5, 0.0]), 0.1, B, np.eye(2))  # fmt: skip
    np.testing.assert_allclose(d, [-0.1, 0.0], atol=1e-15)  # -H^-1 df in u0, cut to 0.1
    assert nu[0] == 0.0


def test_restoration_longer_than_the_radius_is_cut_to_it():
    # far infeasible (u0 >= 0.9 from 0.2): the step is the restoration, radius long
    d, _, _ = qp_step(np.array([1.0, 0.0]), np.array([0.7]), np.array([[-1.0, 0.0]]),
                      np.array([0.2, 0.5]), 0.1, B)  # fmt: skip
    np.testing.assert_allclose(d, [0.1, 0.0], atol=1e-15)


def test_bfgs_recovers_a_quadratic_and_stays_positive_definite():
    from hafc_jax.tuning.sqp import bfgs

    a = np.array([[3.0, 1.0], [1.0, 2.0]])
    h = np.eye(2)
    for s in (np.array([1.0, 0.0]), np.array([0.0, 1.0])):
        h = bfgs(h, s, a @ s)
    np.testing.assert_allclose(h @ np.array([0.0, 1.0]), a @ np.array([0.0, 1.0]), rtol=1e-12)
    h2 = bfgs(h, np.array([1.0, 0.0]), np.array([-1.0, 0.0]))  # negative curvature: damped
    assert np.all(np.linalg.eigvalsh(h2) > 0)


def test_trust_region_accepts_by_merit_and_shrinks_on_rejection():
    st = TrustState(2, 0.1, 10.0)
    u = np.array([[0.5, 0.5], [0.5, 0.5]])
    zero_g = np.zeros((2, 1, 2))
    st.update(u, np.array([1.0, 1.0]), np.array([[-0.1], [-0.1]]), np.ones((2, 2)), zero_g,
              np.array([True, True]), 0.3)  # fmt: skip
    trial, _ = st.steps(B)
    np.testing.assert_allclose(np.linalg.norm(trial - u, axis=1), 0.1)
    # start 0 improves f and stays feasible; start 1 lowers f but violates by more than it gains
    f = np.array([0.9, 0.5])
    g = np.array([[-0.05], [0.1]])
    assert merit(f, g, 10.0)[1] > merit(np.array([1.0]), np.array([[-0.1]]), 10.0)[0]
    acc = st.update(trial, f, g, np.ones((2, 2)), zero_g, np.array([True, True]), 0.3)
    np.testing.assert_array_equal(acc, [True, False])
    np.testing.assert_allclose(st.delta, [0.2, 0.05])  # grown x2 / half the step
    np.testing.assert_allclose(st.u[1], u[1])  # the rejected start stays
    # a diverged trial (status != 0) is never accepted, however low its f
    acc = st.update(trial, np.array([-5.0, -5.0]), g * 0 - 1, np.ones((2, 2)), zero_g,
                    np.array([False, False]), 0.3)  # fmt: skip
    assert not acc.any()


def test_verify_raises_after_a_failure_then_bisects_the_bracket_once():
    """tuner.next_limit: the limits of the checks ``verify`` makes (step 5%)."""
    from hafc_jax.tuning.tuner import next_limit

    assert next_limit([(0.05, True)], 0.05) is None  # held where predicted: no refinement
    assert next_limit([(0.05, False)], 0.05) == pytest.approx(0.0525)
    two_failures = [(0.05, False), (0.0525, False)]
    assert next_limit(two_failures, 0.05) == pytest.approx(0.055125)
    bracket = [(0.05, False), (0.0525, True)]
    assert next_limit(bracket, 0.05) == pytest.approx(0.05125)  # the bracket's midpoint
    assert next_limit([*bracket, (0.05125, True)], 0.05) is None  # 2.5%: fine enough
    assert next_limit([*bracket, (0.05125, False)], 0.05) is None  # keeps the 0.0525 answer
