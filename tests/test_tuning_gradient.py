"""Gradients of the tuning objective on the damaged GTM (issue 9): every learning rate of every
law against central differences (1e-5 relative), batched = single, forward = reverse, and the
objective of ``evaluate`` equal to that of ``simulate``'s metrics.

Horizons are short (1.5 s, the doublet from 0.2 s) and each law compiles one batched gradient
function: the central differences come from the values of the same batch (x0 +- h e_i)."""

import numpy as np
import pytest

from hafc_jax.closed_loop import default_params, load_config, simulate
from hafc_jax.tuning import Objective, evaluate, objective_value
from hafc_jax.tuning.gradient import choose_mode

CONFIG = "configs/gtm_damaged_wing.toml"
SHORT = {"duration_s": 1.5, "doublet_start_s": 0.2, "doublet_half_period_s": 0.5,
         "pe_window_s": [0.2, 1.5]}  # fmt: skip
H = 1e-4  # step in the coordinate (ln p or p)
LAWS = {
    # law: (overrides, point, coordinates, quantities)
    "direct": ({"direct": True, "indirect": "none"}, {"gamma": 2e3, "mu": 0.05},
               {"mu": "linear"}, ("objective", "delay_margin_s", "phase_margin_deg")),
    "lyapunov": ({"direct": False, "indirect": "lyapunov"}, {"lam": 1e4, "eta": 0.1, "r": 10.0},
                 {"eta": "linear"}, ("objective", "ise_q")),
    "rls": ({"direct": True, "indirect": "rls"}, {"gamma": 1e2, "r": 100.0},
            {}, ("objective", "delay_margin_s")),
}  # fmt: skip


def _coords(point, coords):
    return [coords.get(n, "log") for n in point]


def _batch(point, coords):
    """x0 then x0 +- H e_i, as parameter values (N,) per name."""
    names = list(point)
    rows = [dict(point)]
    for n, c in zip(names, _coords(point, coords), strict=True):
        for sign in (1.0, -1.0):
            p = dict(point)
            p[n] = point[n] * np.exp(sign * H) if c == "log" else point[n] + sign * H
            rows.append(p)
    return {n: np.array([r[n] for r in rows]) for n in names}


@pytest.fixture(scope="module", params=list(LAWS))
def law_batch(request):
    over, point, coords, quantities = LAWS[request.param]
    cfg = load_config(CONFIG, {**SHORT, **over})
    res = evaluate(cfg, _batch(point, coords), coords=coords, quantities=quantities)
    return request.param, cfg, point, coords, quantities, res


def test_every_learning_rate_against_central_differences(law_batch):
    law, _, point, _, quantities, res = law_batch
    v = np.asarray(res.values)
    jac = np.asarray(res.jacobian[0])  # (k, n) at x0
    assert res.mode == "forward"
    assert np.all(np.asarray(res.metrics.status) == 0)
    for i, name in enumerate(point):
        fd = (v[1 + 2 * i] - v[2 + 2 * i]) / (2 * H)
        for k, q in enumerate(quantities):
            scale = max(abs(fd[k]), 1e-12 * abs(v[0, k]))
            rel = abs(jac[k, i] - fd[k]) / scale
            assert rel <= 1e-5, (law, name, q, jac[k, i], fd[k], rel)
            assert abs(jac[k, i]) > 0, (law, name, q)  # the rate acts on the quantity


def test_batched_values_equal_simulate(law_batch):
    """Row 0 of the batched evaluation is the objective of ``simulate``'s metrics (one
    definition, ``objective_value``) and its pitch ISE."""
    law, cfg, point, _, _, res = law_batch
    traj = simulate(cfg, default_params(cfg, **point))
    j = float(objective_value(Objective(), traj.metrics, cfg.duration_s))
    assert j == pytest.approx(float(res.values[0, 0]), rel=1e-12)
    assert float(traj.metrics.ise[1]) == pytest.approx(float(res.metrics.ise[0, 1]), rel=1e-12)


def test_reverse_mode_equals_forward():
    """Reverse mode (jacrev, checkpointed scan) = forward mode (jacfwd), on the linear plant
    (cheap to compile), single point against row 0 of a batch of two. The forward function is
    the one `hafc grad` and `hafc tune` compile for tests/test_tuning_objective.py's spec (same
    structure, names, coordinates, quantities, batch): one compile for the three tests."""
    cfg = load_config("configs/linear_damaged_wing.toml", SHORT)
    point, coords = {"gamma": 1e3, "mu": 0.05}, {"mu": "linear"}
    rev = evaluate(cfg, point, coords=coords, mode="reverse")
    fwd = evaluate(cfg, {k: np.array([v, 2 * v]) for k, v in point.items()}, coords=coords,
                   quantities=("objective", "delay_margin_s"))  # fmt: skip
    assert (rev.mode, fwd.mode) == ("reverse", "forward")
    np.testing.assert_allclose(np.asarray(rev.values), np.asarray(fwd.values[0, :1]), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(rev.jacobian), np.asarray(fwd.jacobian[0, :1]),
                               rtol=1e-9)  # fmt: skip
    assert np.all(np.abs(np.asarray(rev.jacobian)) > 0)


def test_mode_choice():
    assert choose_mode(2) == "forward"
    assert choose_mode(4) == "forward"
    assert choose_mode(12) == "reverse"
    assert choose_mode(6, 6) == "forward"
    assert choose_mode(2, mode="reverse") == "reverse"


def test_divergence_is_visible_and_the_same_in_simulate_and_the_gradient(law_batch):
    """Past the divergence edge the objective rises the earlier the run fails (the frozen ISE
    alone falls), and the batched gradient function reports simulate's value for the same
    diverged run (same batch size as the law's fixture: no new compile)."""
    law, cfg, point, coords, quantities, _ = law_batch
    if law != "direct":
        pytest.skip("the direct law's compiled functions are enough")
    gammas = np.array([1e5, 1e6, 1e7, 1e8, 1e9])
    res = evaluate(cfg, {"gamma": gammas, "mu": np.full(5, 0.05)}, coords=coords,
                   quantities=quantities)  # fmt: skip
    st = np.asarray(res.metrics.status)
    tf = np.asarray(res.metrics.failure_time_s)
    j = np.asarray(res.values[:, 0])
    assert np.all(st[1:] != 0)  # 1e6 and above leave their bounds within 1.5 s
    assert np.all(np.diff(tf[1:]) <= 0)  # the larger Gamma, the earlier
    assert np.all(np.diff(j[1:]) >= 0) and j[-1] > j[1]  # ... and the larger the objective
    ise = np.asarray(res.metrics.ise[:, 1])
    assert ise[-1] < ise[1]  # whereas the frozen ISE alone would prefer divergence
    for k in (1, 4):
        traj = simulate(cfg, default_params(cfg, gamma=float(gammas[k]), mu=0.05))
        jk = float(objective_value(Objective(), traj.metrics, cfg.duration_s))
        assert jk == pytest.approx(float(j[k]), rel=1e-9), (gammas[k], jk, j[k])
    # the objective's gradient stays finite for diverged runs (the barrier's); the predicted
    # margin of a frozen run has no meaning and may have none (the tuner does not use it)
    assert np.all(np.isfinite(np.asarray(res.jacobian[:, 0])))
