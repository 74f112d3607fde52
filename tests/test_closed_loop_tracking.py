"""Closed loop on the linear plant: exact tracking with the true matrices, the Fig. 4 baseline,
time-step convergence."""

import numpy as np
import pytest

from hafc_jax.closed_loop import (
    STATUS_OK,
    default_params,
    make_config,
    simulate,
    simulate_batch,
    stack_params,
)
from hafc_jax.control._direct import DirectState

BASE = dict(linear_model="nasa_synthetic", duration_s=10.0, save_every=1)


def _analytic_reference(t, a, amp, t0, half):
    """First-order response of omega_m' = -a (omega_m - r) to the doublet (closed form)."""

    def step(t, ts):
        return np.where(t >= ts, 1.0 - np.exp(-a * (t - ts)), 0.0)

    return amp * (step(t, t0) - 2.0 * step(t, t0 + half) + step(t, t0 + 2 * half))


def test_true_inversion_tracks_reference_model_to_precision():
    cfg = make_config({**BASE, "actuator": "ideal", "inversion_model": "true"})
    traj = simulate(cfg, default_params(cfg))
    h = traj.history
    assert int(traj.metrics.status) == STATUS_OK
    assert np.max(np.abs(h.omega - h.omega_ref)) < 1e-8
    # and the reference itself is the analytic first-order doublet response (RK4, dt = 0.01)
    ref = _analytic_reference(np.asarray(h.t), cfg.ref_a[1], cfg.doublet_amplitude, 1.0, 2.0)
    assert np.max(np.abs(np.asarray(h.omega_ref[:, 1]) - ref)) < 1e-7
    assert np.max(np.abs(h.omega_ref[:, [0, 2]])) == 0.0


@pytest.fixture(scope="module")
def gamma_batch():
    cfg = make_config({**BASE, "direct": True, "save_every": 10})
    gammas = [0.0, 1e3]
    return cfg, simulate_batch(cfg, stack_params([default_params(cfg, gamma=g) for g in gammas]))


def test_no_adaptation_bounded_but_worse_than_direct_law(gamma_batch):
    """Fig. 4: the nominal inversion on the damaged plant stays bounded (status ok, pitch-rate
    error below 2x the command amplitude) but the direct law at Gamma = 1e3 cuts the pitch-rate
    ISE by more than 10x (a 'clearly worse' margin well outside any integration error, which the
    dt test bounds at 1e-2 relative)."""
    cfg, traj = gamma_batch
    m = traj.metrics
    assert np.all(np.asarray(m.status) == STATUS_OK)
    assert float(m.max_abs_error[0, 1]) < 2.0 * cfg.doublet_amplitude
    assert float(m.ise[1, 1]) < 0.1 * float(m.ise[0, 1])
    assert float(m.max_abs_error[1, 1]) < 0.5 * float(m.max_abs_error[0, 1])


def test_halving_dt_changes_ise_below_one_percent():
    # one superset structure (direct + Lyapunov indirect, two compiles) covers no adaptation,
    # the direct law, the Lyapunov law (17) alone and normalised, and the hybrid of the two
    combos = [dict(), dict(gamma=1e3), dict(lam=10.0), dict(lam=1e2, r=10.0),
              dict(gamma=1e2, lam=1e3, r=10.0)]  # fmt: skip
    ises = []
    for dt in (0.01, 0.005):
        cfg = make_config({**BASE, "direct": True, "indirect": "lyapunov", "save_every": 10,
                           "dt": dt})  # fmt: skip
        m = simulate_batch(cfg, stack_params([default_params(cfg, **c) for c in combos])).metrics
        assert np.all(np.asarray(m.status) == STATUS_OK)
        ises.append(np.asarray(m.ise))
    rel = np.abs(ises[0] - ises[1]) / ises[1]
    assert np.all(rel < 1e-2), rel  # measured <= 2e-5 (Gamma = 1e3), the others <= 4e-6
    # the laws act: pitch ISE 1.9e-5, 5.0e-4, 1.0e-2, 1.0e-4 against 5.7e-3 without adaptation
    assert np.all(np.abs(ises[1][1:, 1] / ises[1][0, 1] - 1.0) > 0.5), ises[1][:, 1]


def test_ideal_direct_weights_cancel_the_modelling_error():
    """Sign of u_d: omega_dot_d = omega_dot_m + u_e - u_d gives e_dot = -K e + b (u_d - eps), so
    with weights W* whose W*^T beta_d equals the modelling error the error stays at zero.

    Linear plant whose damage is a pure rate-damping change dA1 (B = B*, A2 = A2*) and whose
    speed row is zero (V = V0, so qn = 1 and beta_d's C2 'qn omega_i' entries are omega_i):
    W*[C2(omega_i), j] = dA1[j, i] makes u_d = dA1 omega, exactly the error of the nominal
    inversion. Ideal actuators (no lag). The same run from W = 0 tracks visibly worse, and
    with the opposite sign of u_d (-W*) it is worse again."""
    import jax
    import jax.numpy as jnp

    from hafc_jax import closed_loop
    from hafc_jax.closed_loop import build, initial_state, resolve, structure
    from hafc_jax.control import N_SIGMA_PI, sigma_pi_index
    from hafc_jax.plant import linear

    cfg = make_config(
        dict(linear_model="nasa_synthetic", direct=True, actuator="ideal", duration_s=4.0,
             save_every=10, direct_basis_gain=1.0)
    )  # fmt: skip
    built = build(cfg)
    pp = built.plant_params
    A = np.asarray(pp.A_nominal).copy()
    B = np.asarray(pp.B_nominal).copy()
    A[linear.IV, :] = 0.0
    B[linear.IV, :] = 0.0
    dA1 = np.array([[-1.5, 0.4, 0.3], [0.6, -1.2, 0.2], [0.1, 0.3, -0.8]])
    Ad = A.copy()
    Ad[linear.RATES, linear.RATES] += dA1
    pp = pp._replace(
        A_nominal=jnp.asarray(A), B_nominal=jnp.asarray(B), A_damaged=jnp.asarray(Ad),
        B_damaged=jnp.asarray(B),
    )  # fmt: skip
    W_star = np.zeros((N_SIGMA_PI, 3))
    for i in range(3):
        W_star[sigma_pi_index("omega", i), :] = dA1[:, i]

    s = structure(cfg)

    def run(params, W0):  # start the direct weights at W0 (traced): the initial state is an input
        z0 = initial_state(s, built.plant, params)._replace(laws=(DirectState(W0),))
        return closed_loop.run(s, built.plant, params, z0)

    f = jax.jit(run)
    lp = default_params(cfg, gamma=10.0)
    params = resolve(cfg, lp)._replace(plant=pp, model=built.model)
    err = {}
    for name, W0 in (("ideal", W_star), ("zero", 0.0 * W_star), ("flipped", -W_star)):
        tr = f(params, jnp.asarray(W0))
        assert int(tr.metrics.status) == STATUS_OK
        err[name] = float(np.max(np.asarray(tr.metrics.max_abs_error)))
    assert err["ideal"] < 1e-8, err
    assert err["zero"] > 1e-4 and err["flipped"] > 1.5 * err["zero"], err
