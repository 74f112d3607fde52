"""Per-axis learning rates (issue 19, item 1): gamma, mu, lam, eta each one number per axis.

- each axis' rate's derivative of the tracking cost on the damaged GTM against central
  differences (1e-5 relative), as tests/test_laws_gradient.py does for the laws' own parameters;
- an axis with rate 0 keeps its column of the weights at zero while the others adapt (the
  direct law's W and the Lyapunov law's Phi);
- the analysis reads a run's three rates per axis: its q-axis numbers with (a, b, c) are those
  of the scalar rate b.
The values of a per-axis run against an independent implementation are in
tests/test_benchmark_gtm_port.py (the NumPy port's per-axis rows).
"""

import numpy as np
import pytest

from hafc_jax.analysis import Inputs, analyze_batch
from hafc_jax.analysis.excitation import learning_inputs
from hafc_jax.closed_loop import default_params, load_config, simulate_batch, stack_params
from hafc_jax.tuning import evaluate

CONFIG = "configs/gtm_damaged_wing.toml"
SHORT = {"duration_s": 1.5, "doublet_start_s": 0.2, "doublet_half_period_s": 0.5,
         "pe_window_s": [0.2, 1.5], "mu": 0.1}  # fmt: skip
H = 1e-4  # step in the coordinate (ln p)
POINT = {"gamma_p": 500.0, "gamma_q": 2e3, "gamma_r": 1e3}
QUANTITIES = ("objective", "ise_q")


def test_each_axis_rate_against_central_differences():
    # the five-point stencil (error O(h^4)): the roll rate's effect on the objective is small
    # enough that the three-point one's O(h^2) error reaches 1e-5 of it (1.2e-5)
    cfg = load_config(CONFIG, SHORT, parse_strings=False)
    names = list(POINT)
    rows = [dict(POINT)]
    for n in names:
        for step in (1.0, -1.0, 2.0, -2.0):
            rows.append({**POINT, n: POINT[n] * np.exp(step * H)})
    batch = {n: np.array([r[n] for r in rows]) for n in names}
    res = evaluate(cfg, batch, quantities=QUANTITIES)
    v, jac = np.asarray(res.values), np.asarray(res.jacobian[0])
    assert np.all(np.asarray(res.metrics.status) == 0)
    for i, name in enumerate(names):
        fp, fm, f2p, f2m = (v[1 + 4 * i + k] for k in range(4))
        fd = (8.0 * (fp - fm) - (f2p - f2m)) / (12.0 * H)
        for k, q in enumerate(QUANTITIES):
            rel = abs(jac[k, i] - fd[k]) / max(abs(fd[k]), 1e-12 * abs(v[0, k]))
            assert rel <= 1e-5, (name, q, jac[k, i], fd[k], rel)
            assert abs(jac[k, i]) > 0, (name, q)


@pytest.mark.parametrize(
    ("laws", "rates", "leaf"),
    [(["direct"], {"gamma": (1e3, 1e3, 0.0)}, "W"),
     (["lyapunov"], {"lam": (1e3, 1e3, 0.0), "eta": 0.1, "r": 1.0}, "Phi")],
)  # fmt: skip
def test_an_axis_with_rate_zero_keeps_its_weights_at_zero(laws, rates, leaf):
    cfg = load_config(CONFIG, {**SHORT, "laws": laws}, parse_strings=False)
    traj = simulate_batch(cfg, stack_params([default_params(cfg, **rates)]))
    w = np.asarray(getattr(traj.final, leaf))[0]
    assert np.all(w[:, 2] == 0.0)
    assert np.min(np.max(np.abs(w[:, :2]), axis=0)) > 1e-6  # the p and q columns adapted


def test_the_analysis_reads_the_rates_per_axis():
    kp, ki = np.array([[3.0, 3.0, 3.0]]), np.array([[3.0, 3.0, 3.0]])
    pe = {"alpha0": np.full((1, 3), 0.4), "alpha1": np.full((1, 3), 0.2),
          "gamma_pe": np.full((1, 3), 0.05)}  # fmt: skip
    rates = {"gamma_p": 10.0, "gamma_q": 300.0, "gamma_r": 3e3, "mu_p": 0.5, "mu_q": 0.5,
             "mu_r": 0.5}  # fmt: skip
    per_axis = learning_inputs({k: np.array([v]) for k, v in rates.items()}, "direct")
    assert per_axis["gamma"].shape == (1, 3)
    a = analyze_batch(Inputs(kp, ki, **per_axis, **pe), "direct")
    for axis, g in enumerate((10.0, 300.0, 3e3)):
        one = learning_inputs({"gamma": np.array([g]), "mu": np.array([0.5])}, "direct")
        b = analyze_batch(Inputs(kp, ki, **one, **pe), "direct")
        for key in ("plant_delay_margin_s", "g", "c"):
            np.testing.assert_array_equal(np.asarray(a[key])[:, axis], np.asarray(b[key])[:, axis])
