"""Nguyen's optimal control modification (hafc_jax/laws/ocm.py): its derivative against its
equation with b^T P A^-1 b solved numerically, nu = 0 against the paper's direct law with
mu = 0 (bitwise), and its linear asymptotic property: as Gamma -> infinity the loop tends to the
fixed PI controller k_p_bar = k_p + k_i (k_i + 1) / (nu k_p), k_i_bar = k_i (1 + 1/nu), checked
against large-Gamma simulations on the linear plant (the gap shrinks as 1/Gamma) and, for the
margins, against the analysis' coupling (docs/analysis.md, "Laws beyond the paper")."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.analysis import Inputs, analyze
from hafc_jax.closed_loop import default_params, load_config, simulate
from hafc_jax.control import error_matrices, lyapunov_p
from hafc_jax.control._direct import DirectState
from hafc_jax.laws import LAWS, Bases, LawSignals
from hafc_jax.laws.ocm import error_gain

LIN = "configs/linear_damaged_wing.toml"
SHORT = {"duration_s": 3.0, "doublet_start_s": 0.5, "doublet_half_period_s": 1.0}


def _flat(traj):
    return [np.asarray(x) + 0.0 for x in jax.tree_util.tree_leaves(traj)]


def limit_gains(kp, ki, nu):
    """The PI gains the loop tends to as Gamma -> infinity."""
    return kp + ki * (ki + 1.0) / (nu * kp), ki * (1.0 + 1.0 / nu)


def limit_margins(kp_bar, ki_bar):
    """Plant-input loop (k_p_bar s + k_i_bar) / s^2: crossover, phase margin (deg), delay (s)."""
    wc = np.sqrt(0.5 * (kp_bar**2 + np.sqrt(kp_bar**4 + 4.0 * ki_bar**2)))
    pm = np.arctan2(kp_bar * wc, ki_bar)
    return wc, np.degrees(pm), pm / wc


def test_the_error_gain_is_b_P_A_inverse_b():
    kp, ki = np.array([3.0, 12.0, 5.0]), np.array([3.0, 36.0, 2.0])
    k, b = error_matrices(kp, ki)
    p = lyapunov_p(kp, ki)  # numerical solution of (16), Q = I
    m = np.asarray(b).T @ np.asarray(p) @ np.linalg.solve(-np.asarray(k), np.asarray(b))
    np.testing.assert_allclose(m, np.diag(np.asarray(error_gain(kp, ki))), atol=1e-14)


def test_the_derivative_is_the_equation():
    law = LAWS["ocm"]
    rng = np.random.default_rng(1)
    W, beta, ePb = rng.normal(size=(46, 3)), rng.normal(size=46), rng.normal(size=3)
    kp, ki = np.array([3.0, 12.0, 5.0]), np.array([3.0, 36.0, 2.0])
    params = type("P", (), {"learning": type("L", (), {"gamma": 7.0, "nu": 0.3}),
                            "gains": type("G", (), {"kp": jnp.asarray(kp),
                                                    "ki": jnp.asarray(ki)})})  # fmt: skip
    sig = LawSignals(Bases(jnp.asarray(beta), (), None), jnp.asarray(ePb), *([None] * 6))
    d = law.derivative(params, DirectState(jnp.asarray(W)), sig)
    k, b = error_matrices(kp, ki)
    M = np.asarray(b).T @ np.asarray(lyapunov_p(kp, ki)) @ np.linalg.solve(-np.asarray(k), b)
    want = -7.0 * np.outer(beta, ePb - 0.3 * (beta @ W) @ M)
    np.testing.assert_allclose(d.W, want, rtol=1e-12)


def test_nu_zero_is_the_direct_law_with_mu_zero_bitwise():
    over = {**SHORT, "direct": False, "indirect": "none"}
    a = load_config(LIN, {**over, "laws": ["ocm"]}, parse_strings=False)
    b = load_config(LIN, {**over, "laws": ["direct"]}, parse_strings=False)
    ta = simulate(a, default_params(a, gamma=2e3, nu=0.0, mu=0.5))  # mu: not read
    tb = simulate(b, default_params(b, gamma=2e3, mu=0.0, nu=0.5))  # nu: not read
    for x, y in zip(_flat(ta), _flat(tb), strict=True):
        assert x.tobytes() == y.tobytes()


@pytest.mark.parametrize("nu", [0.5, 2.0])
def test_large_gamma_tends_to_the_limit_pi_loop(nu):
    """Gamma = 5e5/nu and 5e6/nu: the fast rate c = Gamma alpha0 nu / (2 k_i^2) is about 280
    and 2800 /s (dt = 0.5 ms keeps RK4 stable); the gap to the PI loop falls tenfold."""
    over = {**SHORT, "direct": False, "indirect": "none", "dt": 5e-4}
    cfg = load_config(LIN, {**over, "laws": ["ocm"]}, parse_strings=False)
    kp, ki = np.asarray(cfg.kp), np.asarray(cfg.ki)
    kb, kib = limit_gains(kp, ki, nu)
    pi = load_config(LIN, {**over, "kp": list(kb), "ki": list(kib)}, parse_strings=False)
    q_pi = np.asarray(simulate(pi, default_params(pi)).history.omega[:, 1])
    gaps = []
    for gamma in (5e5 / nu, 5e6 / nu):
        tr = simulate(cfg, default_params(cfg, gamma=gamma, nu=nu))
        assert int(tr.metrics.status) == 0
        q = np.asarray(tr.history.omega[:, 1])
        gaps.append(np.max(np.abs(q - q_pi)) / np.max(np.abs(q_pi)))
    # measured: nu = 0.5: 1.8e-2, 1.3e-3; nu = 2: 4.9e-3, 4.3e-4
    assert gaps[1] < 0.15 * gaps[0] and gaps[1] < 2e-3, gaps


@pytest.mark.parametrize("nu", [0.1, 0.5, 2.0, 10.0])
def test_the_analysis_margins_tend_to_the_closed_form(nu):
    """At c / w_c = 1e4 and 1e5 (c the fast rate, w_c the limit loop's crossover) the analysis'
    plant-input phase and delay margins are within 1e-4 and 1e-5 of the closed form, the error
    falling as 1/Gamma (measured: 0.3-0.6 / (c / w_c))."""
    kp, ki, alpha0 = np.array([[12.0, 12.0, 12.0]]), np.array([[36.0, 36.0, 36.0]]), 1.7
    wc, pm, dm = limit_margins(*limit_gains(kp, ki, nu))
    errs = []
    for ratio in (1e4, 1e5):
        gamma = ratio * wc[0, 1] * 2.0 * 36.0**2 / (alpha0 * nu)
        an = analyze(Inputs(kp, ki, gamma, 0.0, 0.0, 0.0, alpha0, 1.0, 1.0), ("ocm",), nu=nu)
        e_pm = np.max(np.abs(an.margins.plant.phase_margin_deg / pm - 1.0))
        e_dm = np.max(np.abs(an.margins.plant.delay_margin_s / dm - 1.0))
        errs.append(max(e_pm, e_dm))
        assert errs[-1] < 10.0 / ratio, (ratio, e_pm, e_dm)
    assert 8.0 < errs[0] / errs[1] < 12.0, errs


def test_the_closed_form_margins():
    """At k_p = 12, k_i = 36: nu -> infinity is the PI loop's 108 ms (README, no adaptation);
    nu = 0.5 gives w_c = 234 rad/s, 89.89 deg, 6.70 ms."""
    wc, pm, dm = limit_margins(12.0, 36.0)
    np.testing.assert_allclose(dm, 0.108, atol=5e-4)
    wc, pm, dm = limit_margins(*limit_gains(12.0, 36.0, 0.5))
    np.testing.assert_allclose([wc, pm, dm], [234.0, 89.887, 6.704e-3], rtol=2e-4)
