"""The dead-zone modification (hafc_jax/laws/deadzone.py), the law added by docs/design.md's
recipe in a commit of its own: its derivative against its equation (written here in NumPy),
delta = 0 against the paper's direct law with mu = 0 (bitwise up to the sign of zeros: the
direct law adds 0 * ||e'Pb|| W, so a -0 there is +0), a zone wider than the run's errors against
the loop without an adaptive law (bitwise: the weights never move), its
analysis against the direct law's at mu = 0 (the incremental law outside the zone), and the
gradient of the tracking cost with respect to Gamma and delta against central differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.analysis import Inputs, analyze
from hafc_jax.closed_loop import default_params, load_config, simulate
from hafc_jax.control._direct import DirectState
from hafc_jax.laws import LAWS, Bases, LawSignals
from hafc_jax.tuning import evaluate

LIN = "configs/linear_damaged_wing.toml"
SHORT = {"duration_s": 3.0, "doublet_start_s": 0.5, "doublet_half_period_s": 1.0,
         "direct": False, "indirect": "none"}  # fmt: skip


def _flat(traj):
    return [np.asarray(x) + 0.0 for x in jax.tree_util.tree_leaves(traj)]


@pytest.mark.parametrize("delta", [0.0, 0.3, 0.8, 5.0])
def test_the_derivative_is_the_equation(delta):
    law = LAWS["deadzone"]
    rng = np.random.default_rng(2)
    W, beta = rng.normal(size=(46, 3)), rng.normal(size=46)
    ePb = np.array([-1.2, 0.5, 0.0])  # outside, inside/outside by delta, exactly zero
    learning = type("L", (), {"gamma": np.array([7.0, 3.0, 2.0]), "deadzone": delta})
    params = type("P", (), {"learning": learning})
    sig = LawSignals(Bases(jnp.asarray(beta), (), None), jnp.asarray(ePb), *([None] * 6))
    d = law.derivative(params, DirectState(jnp.asarray(W)), sig)
    zoned = np.where(np.abs(ePb) > delta, ePb - delta * np.sign(ePb), 0.0)
    np.testing.assert_allclose(d.W, -np.array([7.0, 3.0, 2.0]) * np.outer(beta, zoned),
                               rtol=1e-14, atol=0)  # fmt: skip


def test_delta_zero_is_the_direct_law_with_mu_zero_bitwise():
    a = load_config(LIN, {**SHORT, "laws": ["deadzone"]}, parse_strings=False)
    b = load_config(LIN, {**SHORT, "laws": ["direct"]}, parse_strings=False)
    ta = simulate(a, default_params(a, gamma=2e3, deadzone=0.0, mu=0.5))  # mu: not read
    tb = simulate(b, default_params(b, gamma=2e3, mu=0.0, deadzone=0.5))  # deadzone: not read
    assert np.abs(np.asarray(ta.final.W)).max() > 0.1  # the law did learn
    for x, y in zip(_flat(ta), _flat(tb), strict=True):
        assert x.tobytes() == y.tobytes()


def test_a_zone_wider_than_the_errors_is_the_loop_without_a_law():
    """|e^T P b| <= p12 |int e| + p22 |e| stays far below 10 here (p12 = 0.014, p22 = 0.043
    with the config's gains; the errors are below 1 rad/s): W stays 0, u_d = 0."""
    a = load_config(LIN, {**SHORT, "laws": ["deadzone"]}, parse_strings=False)
    b = load_config(LIN, {**SHORT, "laws": []}, parse_strings=False)
    ta = simulate(a, default_params(a, gamma=2e3, deadzone=10.0))
    tb = simulate(b, default_params(b))
    assert not np.any(np.asarray(ta.final.W))
    for f in ("omega", "x", "surfaces"):
        x, y = np.asarray(getattr(ta.history, f)), np.asarray(getattr(tb.history, f))
        assert (x + 0.0).tobytes() == (y + 0.0).tobytes(), f
    np.testing.assert_array_equal(ta.metrics.ise, tb.metrics.ise)


def test_the_zone_trades_tracking_for_smoothness_on_the_linear_plant():
    """Regression guard of the documented behaviour (docs/controller.md): a zone on e^T P b
    lets the error sit on p12 int e + p22 e = 0, which decays at p12/p22 = 0.32 /s, so the
    tracking error grows with delta while the high-frequency fraction falls (measured
    2026-12-25: roll max error 0.077, 0.136, 0.318 rad/s and HF fraction 0.107, 0.081, 0.037 at
    delta = 0, 1e-3, 1e-2)."""
    cfg = load_config(LIN, {**SHORT, "laws": ["deadzone"]}, parse_strings=False)
    runs = [simulate(cfg, default_params(cfg, gamma=2e3, deadzone=d)).metrics
            for d in (0.0, 1e-3, 1e-2)]  # fmt: skip
    err = [float(m.max_abs_error[0]) for m in runs]
    hf = [float(m.hf_fraction) for m in runs]
    assert err[0] < err[1] < err[2], err
    assert hf[0] > hf[1] > hf[2], hf


def test_the_analysis_is_the_direct_law_at_mu_zero():
    """Outside the zone d(s(v) v)/dv = 1: the incremental law is the direct law with mu = 0,
    so every analysed number (roots, radii, margins) is the direct law's at mu = 0."""
    kp, ki = np.array([[3.0, 12.0, 5.0]]), np.array([[3.0, 36.0, 2.0]])
    gamma = np.array([[10.0], [300.0], [4e3]])
    inp = Inputs(kp, ki, gamma, 0.5, 0.0, 0.0, 0.7, 1.0, 0.4)  # mu = 0.5: the law must not read it
    dz = analyze(inp, ("deadzone",), deadzone=0.05)
    dr = analyze(Inputs(kp, ki, gamma, 0.0, 0.0, 0.0, 0.7, 1.0, 0.4), ("direct",))
    # the numbers (the paper's approximations (33)-(35) are the paper case's only)
    fields = ("coupling", "charpoly", "eig", "radius_exact", "margins")  # not the inputs echoed
    leaves = [(x, y) for f in fields for x, y in zip(jax.tree_util.tree_leaves(getattr(dz, f)),
              jax.tree_util.tree_leaves(getattr(dr, f)), strict=True)]  # fmt: skip
    assert len(leaves) > 10
    for x, y in leaves:
        np.testing.assert_array_equal(x, y)


def test_gamma_and_delta_against_central_differences():
    """The linear plant, 3 s; the point delta = 1e-3 sits where the zone is crossed often (the
    cost depends on it: the pitch ISE is 12x delta = 0's)."""
    cfg = load_config(LIN, {**SHORT, "laws": ["deadzone"]}, parse_strings=False)
    point, h = {"gamma": 2e3, "deadzone": 1e-3}, 1e-4  # h: step in ln p
    rows = [dict(point)]
    for n in point:
        rows += [{**point, n: point[n] * np.exp(s * h)} for s in (1.0, -1.0)]
    batch = {n: np.array([r[n] for r in rows]) for n in point}
    quantities = ("objective", "ise_q")
    res = evaluate(cfg, batch, quantities=quantities)
    v, jac = np.asarray(res.values), np.asarray(res.jacobian[0])
    assert np.all(np.asarray(res.metrics.status) == 0)
    for i, name in enumerate(point):
        fd = (v[1 + 2 * i] - v[2 + 2 * i]) / (2 * h)
        for k, q in enumerate(quantities):
            rel = abs(jac[k, i] - fd[k]) / abs(fd[k])
            assert rel <= 1e-5, (name, q, jac[k, i], fd[k], rel)
