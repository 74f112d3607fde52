"""The sigma-modification (hafc_jax/laws/sigma.py): its derivative against its equation,
sigma = 0 against the paper's direct law with mu = 0 (bitwise), and its coupling against the
simulation on the linear plant: at large Gamma the weights sit on W = -beta_d e^T P b / sigma,
so u_d = -(beta_d^T beta_d / sigma) e^T P b, the PI loop with the analysis' g / c added to its
gains (docs/analysis.md, "Laws beyond the paper")."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.analysis import Inputs, analyze, pi_lyapunov
from hafc_jax.closed_loop import default_params, load_config, simulate
from hafc_jax.control._direct import DirectState
from hafc_jax.laws import LAWS, Bases, LawSignals

LIN = "configs/linear_damaged_wing.toml"
SHORT = {"duration_s": 3.0, "doublet_start_s": 0.5, "doublet_half_period_s": 1.0}


def _flat(traj):
    return [np.asarray(x) + 0.0 for x in jax.tree_util.tree_leaves(traj)]


def test_the_derivative_is_the_equation():
    law = LAWS["sigma"]
    rng = np.random.default_rng(0)
    W, beta, ePb = rng.normal(size=(46, 3)), rng.normal(size=46), rng.normal(size=3)
    learning = type("L", (), {"gamma": 7.0, "sigma": 0.3})
    params = type("P", (), {"learning": learning})
    sig = LawSignals(Bases(jnp.asarray(beta), (), None), jnp.asarray(ePb), *([None] * 6))
    d = law.derivative(params, DirectState(jnp.asarray(W)), sig)
    np.testing.assert_allclose(d.W, -7.0 * (np.outer(beta, ePb) + 0.3 * W), rtol=1e-14)


def test_sigma_zero_is_the_direct_law_with_mu_zero_bitwise():
    over = {**SHORT, "direct": False, "indirect": "none"}
    a = load_config(LIN, {**over, "laws": ["sigma"]}, parse_strings=False)
    b = load_config(LIN, {**over, "laws": ["direct"]}, parse_strings=False)
    ta = simulate(a, default_params(a, gamma=2e3, sigma=0.0, mu=0.5))  # mu: not read
    tb = simulate(b, default_params(b, gamma=2e3, mu=0.0, sigma=0.5))  # sigma: not read
    for x, y in zip(_flat(ta), _flat(tb), strict=True):
        assert x.tobytes() == y.tobytes()


@pytest.mark.parametrize("sigma", [0.05, 0.2])
def test_large_gamma_is_the_pi_loop_with_the_coupling_ratio(sigma):
    """g / c = alpha0 / sigma: u_d -> -(alpha0 / sigma) (p12 int e + p22 e), so the loop is the
    PI loop with k_p + (alpha0/sigma) p22, k_i + (alpha0/sigma) p12 (alpha0 the run's mean
    beta_d^T beta_d; beta_d moves a little, hence not exact)."""
    over = {**SHORT, "direct": False, "indirect": "none", "dt": 5e-4}
    cfg = load_config(LIN, {**over, "laws": ["sigma"]}, parse_strings=False)
    kp, ki = np.asarray(cfg.kp), np.asarray(cfg.ki)
    gamma = 2e3 / sigma  # Gamma sigma = 2000 /s: fast against the loop; RK4 needs dt < 1.4 ms
    tr = simulate(cfg, default_params(cfg, gamma=gamma, sigma=sigma))
    alpha0 = float(tr.metrics.pe_alpha0[1])
    p = pi_lyapunov(kp, ki)
    k = alpha0 / sigma
    gains = {"kp": list(kp + k * np.asarray(p.p22)), "ki": list(ki + k * np.asarray(p.p12))}
    pi = load_config(LIN, {**over, **gains}, parse_strings=False)
    tp = simulate(pi, default_params(pi))
    q, qp = np.asarray(tr.history.omega[:, 1]), np.asarray(tp.history.omega[:, 1])
    rel = np.max(np.abs(q - qp)) / np.max(np.abs(qp))
    assert int(tr.metrics.status) == 0
    assert rel < 0.01, rel  # measured 2.5e-3 (sigma = 0.05), 8e-4 (0.2)
    # the analysis' coupling is that ratio: g / c = alpha0 / sigma
    an = analyze(Inputs(kp[None], ki[None], gamma, 0.0, 0.0, 0.0, alpha0, 1.0, 1.0), ("sigma",),
                 sigma=sigma)  # fmt: skip
    np.testing.assert_allclose(an.coupling.g / an.coupling.c, k, rtol=1e-12)
