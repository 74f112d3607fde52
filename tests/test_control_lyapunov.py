"""P of Eq. (16), the paper's closed form, the bases and the guarded inversion."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose

from hafc_jax import control
from hafc_jax.plant import Measurement

GAINS = [((3.0, 3.0, 3.0), (3.0, 3.0, 3.0)), ((2.0, 4.0, 1.5), (1.0, 5.0, 0.7))]


@pytest.mark.parametrize("kp,ki", GAINS)
def test_p_solves_lyapunov_and_matches_closed_form(kp, ki):
    K, b = control.error_matrices(jnp.array(kp), jnp.array(ki))
    P = np.asarray(control.lyapunov_p(jnp.array(kp), jnp.array(ki)))
    assert_allclose(K.T @ P + P @ K, np.eye(6), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert_allclose(P, control.pi_lyapunov_matrix(jnp.array(kp), jnp.array(ki)), rtol=1e-12)
    # scalar closed form worked by hand: p12 = 1/(2 ki), p22 = (1 + 1/ki)/(2 kp)
    assert_allclose(P[1, 4], 0.5 / ki[1], rtol=1e-12)
    assert_allclose(P[4, 4], (1 + 1 / ki[1]) / (2 * kp[1]), rtol=1e-12)


def test_error_dynamics_eigenvalues_eq8():
    kp, ki = 3.0, 3.0
    K, _ = control.error_matrices(jnp.full(3, kp), jnp.full(3, ki))
    ev = np.sort_complex(np.linalg.eigvals(np.asarray(K)))
    root = np.sqrt(complex(kp**2 / 4 - ki))
    expect = np.sort_complex(np.array([kp / 2 + root, kp / 2 - root] * 3))
    assert_allclose(ev, expect, atol=1e-9)


def _basis_args(rng):
    s = control.BasisScales(
        rho_v2_trim=jnp.asarray(0.0023 * 150.0**2), speed_trim=jnp.asarray(150.0)
    )
    return s, dict(
        omega=jnp.asarray(rng.normal(size=3) * 0.1),
        alpha=jnp.asarray(0.08),
        beta=jnp.asarray(0.01),
        rho=jnp.asarray(0.0023),
        speed=jnp.asarray(152.0),
        uvw=jnp.asarray([150.0, 1.0, 12.0]),
        theta=jnp.asarray(0.07),
        phi=jnp.asarray(0.02),
        throttle=jnp.asarray(0.35),
        surfaces=jnp.asarray([-0.1, 0.03, 0.0]),
    )


def test_sigma_pi_basis_has_46_terms_and_is_order_one_at_trim():
    s, kw = _basis_args(np.random.default_rng(0))
    k = {n: kw[n] for n in ("alpha", "beta", "rho", "uvw", "theta", "phi", "throttle")}
    zero = jnp.zeros(3)
    meas = Measurement(omega=kw["omega"], x=zero, V=kw["speed"], omega_dot=zero, **k)
    beta = np.asarray(control.sigma_pi_basis(s, meas, kw["omega"], kw["surfaces"]))
    assert beta.shape == (46,) == (control.N_SIGMA_PI,)
    assert abs(beta[0] - 0.0023 * 152.0**2 / (0.0023 * 150.0**2)) < 1e-12  # qn
    assert np.max(np.abs(beta)) < 1.1
    # W_{q,q}: the C2 element qn * q * 1
    i = control.sigma_pi_index("omega", 1)
    assert_allclose(beta[i], beta[0] * float(kw["omega"][1]), rtol=1e-12)
    i = control.sigma_pi_index("delta", 1)
    assert_allclose(beta[i], beta[0] * 0.03, rtol=1e-12)


@pytest.mark.parametrize("kind", ["reduced", "gtm"])
def test_revised_model_reproduces_phi_theta(kind):
    rng = np.random.default_rng(1)
    s, kw = _basis_args(rng)
    vals = control.indirect_basis_values(kind, s, kw["alpha"], kw["beta"], kw["rho"], kw["speed"])
    xs = control.indirect_x_scale(kind, s)
    n = control.indirect_size(kind)
    x = jnp.asarray([3.0, 0.01, -0.02])
    d = jnp.asarray(rng.normal(size=3) * 0.05)
    Theta = control.indirect_regressor(vals, xs, kw["omega"], x, d)
    assert Theta.shape == (n,)
    Phi = jnp.asarray(rng.normal(size=(n, 3)))
    dA1, dA2, dB = control.revised_model_increments(Phi, vals, xs)
    assert_allclose(Phi.T @ Theta, dA1 @ kw["omega"] + dA2 @ x + dB @ d, rtol=1e-12, atol=1e-14)


def test_guarded_solve_exact_when_regular_and_finite_when_singular():
    rng = np.random.default_rng(2)
    B = jnp.asarray(rng.normal(size=(3, 3)) * 30.0)
    rhs = jnp.asarray(rng.normal(size=3))
    assert_allclose(control.guarded_solve(B, rhs, 1e-6), np.linalg.solve(B, rhs), rtol=1e-9)
    Bs = B.at[:, 2].set(0.0)
    out = control.guarded_solve(Bs, rhs, 1e-3)
    assert np.all(np.isfinite(out)) and np.max(np.abs(out)) <= np.linalg.norm(rhs) / 2e-3 + 1e-9
    g = jax.grad(lambda b: jnp.sum(control.guarded_solve(b, rhs, 1e-3)))(Bs)
    assert np.all(np.isfinite(g))


def test_direct_law_signs_and_e_modification():
    from hafc_jax.control import direct

    st = direct.init(46)._replace(W=jnp.ones((46, 3)))
    beta = jnp.linspace(0, 1, 46)
    ePb = jnp.array([0.0, 2.0, 0.0])
    d = direct.derivative(direct.DirectParams(jnp.asarray(10.0), jnp.asarray(0.5)), st, beta, ePb)
    expect = -10.0 * (np.outer(beta, ePb) + 0.5 * 2.0 * np.ones((46, 3)))
    assert_allclose(d.W, expect, rtol=1e-12)


def test_rls_normalisation_is_m_squared():
    from hafc_jax.control import rls

    st = rls.init(rls.RLSParams(jnp.asarray(4.0)), 2)
    Theta = jnp.array([1.0, 0.0])
    d = rls.derivative(st, Theta, jnp.array([1.0, 0.0, 0.0]))
    m2 = 1.0 + 4.0  # 1 + Theta^T R Theta
    assert_allclose(d.R[0, 0], -16.0 / m2, rtol=1e-12)
    assert_allclose(d.Phi[0, 0], 4.0 / m2, rtol=1e-12)
