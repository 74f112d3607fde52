"""Gradients of the tracking cost with respect to the learning parameters of the laws beyond the
paper, against central differences (as tests/test_tuning_gradient.py for the paper's laws):
the damaged GTM, 1.5 s, each law one batched gradient function whose central differences come
from the values of the same batch (x0 +- h e_i)."""

import numpy as np
import pytest

from hafc_jax.closed_loop import load_config
from hafc_jax.tuning import evaluate

CONFIG = "configs/gtm_damaged_wing.toml"
SHORT = {"duration_s": 1.5, "doublet_start_s": 0.2, "doublet_half_period_s": 0.5,
         "pe_window_s": [0.2, 1.5]}  # fmt: skip
H = 1e-4  # step in the coordinate (ln p)
LAWS = {
    # law: (point, quantities)
    # Gamma sigma dt = 0.4: inside RK4's stability limit 2.78 (sigma = 0.3 diverges numerically)
    "sigma": ({"gamma": 2e3, "sigma": 0.02}, ("objective", "ise_q", "delay_margin_s")),
    "ocm": ({"gamma": 2e3, "nu": 0.5}, ("objective", "ise_q", "delay_margin_s")),
}


@pytest.mark.parametrize("law", list(LAWS))
def test_the_laws_parameters_against_central_differences(law):
    point, quantities = LAWS[law]
    cfg = load_config(CONFIG, {**SHORT, "laws": [law]}, parse_strings=False)
    names = list(point)
    rows = [dict(point)]
    for n in names:
        for sign in (1.0, -1.0):
            rows.append({**point, n: point[n] * np.exp(sign * H)})
    batch = {n: np.array([r[n] for r in rows]) for n in names}
    res = evaluate(cfg, batch, quantities=quantities)
    v, jac = np.asarray(res.values), np.asarray(res.jacobian[0])
    assert np.all(np.asarray(res.metrics.status) == 0)
    for i, name in enumerate(names):
        fd = (v[1 + 2 * i] - v[2 + 2 * i]) / (2 * H)
        for k, q in enumerate(quantities):
            rel = abs(jac[k, i] - fd[k]) / max(abs(fd[k]), 1e-12 * abs(v[0, k]))
            assert rel <= 1e-5, (law, name, q, jac[k, i], fd[k], rel)
            assert abs(jac[k, i]) > 0, (law, name, q)
