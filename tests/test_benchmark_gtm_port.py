"""The NumPy port of the GTM closed loop (tests/reference/numpy_port/gtm.py) computes what the
engine
computes: its metrics and final weights (W, Phi) equal hafc_jax.closed_loop.simulate /
simulate_batch to 1e-9 relative on a short horizon of the hybrid RLS law on the damaged GTM, so
benchmarks/gtm_throughput.py's speed ratios compare like with like.

configs/gtm_damaged_wing.toml with indirect = "rls", 1.5 s with the doublet at 0.3-0.9 s (the
weights adapt), one batch of six combinations: no adaptation, two hybrid settings, one that
diverges (status and freeze time agree), two with per-axis rates (issue 19). One compiled
function keeps the test short: the per-combination flavour is compared with rows of the batch
(``simulate_batch`` rows equal ``simulate`` on the GTM: tests/test_closed_loop_structure.py,
tests/test_closed_loop_batch.py).
The port's aero build-up is also checked against the independent scipy reference of
tests/test_aircraft_aero.py (RegularGridInterpolator straight from the vendored tables).
"""

import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from hafc_jax.closed_loop import default_params, load_config, simulate_batch, stack_params

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "reference"))
import numpy_port as ng  # noqa: E402  (one port, its plant switched by the config)
from numpy_port import gtm as ng_gtm  # noqa: E402

CFG = load_config(
    ROOT / "configs" / "gtm_damaged_wing.toml",
    {
        "indirect": "rls",
        "duration_s": 1.5,
        "doublet_start_s": 0.3,
        "doublet_half_period_s": 0.3,
    },
)
RTOL = 1e-9
SETS = [
    dict(gamma=0.0, r=0.0),  # no adaptation
    dict(gamma=1e2, r=10.0, mu=0.1),
    dict(gamma=1e3, r=1e3, doublet_amplitude=0.1),
    dict(gamma=1e3, r=100.0, doublet_amplitude=-3.0),  # leaves the bounds at 1.38 s
    # per-axis rates (issue 19): each axis' column of W its own Gamma and mu
    dict(gamma=(3e2, 1e3, 3e3), mu=(0.0, 0.1, 0.5), r=10.0),
    dict(gamma=(1e3, 1e3, 0.0), r=10.0),  # no yaw adaptation
]
DIVERGING = 3
PER_AXIS, NO_YAW = 4, 5


def _assert_same(port: dict, traj, index=None):
    # the port computes every metric the engine reports (a new metric needs its port line)
    assert set(traj.metrics._fields) <= set(port), set(traj.metrics._fields) - set(port)
    for name, v in port.items():
        if name in ("W", "Phi"):
            ref = getattr(traj.final, name)
        else:
            ref = getattr(traj.metrics, name)
        ref = np.asarray(ref) if index is None else np.asarray(ref)[index]
        v = np.asarray(v) if index is None else np.asarray(v)[index]
        if name == "status":
            np.testing.assert_array_equal(v, ref, err_msg=name)
            continue
        scale = max(float(np.max(np.abs(ref[np.isfinite(ref)]), initial=0.0)), 1e-300)
        np.testing.assert_allclose(v, ref, rtol=RTOL, atol=RTOL * scale, err_msg=name)


@pytest.fixture(scope="module")
def model():
    return ng.port_model(CFG)


@pytest.fixture(scope="module")
def batch():
    pb = stack_params([default_params(CFG, **s) for s in SETS])
    return pb, simulate_batch(CFG, pb)


def test_vectorised_equals_simulate_batch(model, batch):
    pb, traj = batch
    with np.errstate(all="ignore"):  # the frozen diverged run may overflow in its trial step
        port = ng.simulate_vectorised(CFG, model, pb)
    status = np.asarray(traj.metrics.status)
    np.testing.assert_array_equal(status, [0, 0, 0, 1, 0, 0])
    assert np.isfinite(np.asarray(traj.metrics.failure_time_s)[DIVERGING])
    # the laws adapted: the comparison is not trivial
    assert np.max(np.abs(port["W"][1])) > 1e-3 and np.max(np.abs(port["Phi"][2])) > 1e-2
    # the port's per-axis law: the yaw column stays at zero with Gamma_r = 0, the others adapt
    assert np.all(port["W"][NO_YAW][:, 2] == 0) and np.abs(port["W"][NO_YAW][:, :2]).max() > 1e-3
    assert np.abs(port["W"][PER_AXIS]).max(axis=0).min() > 1e-4
    for i in range(len(SETS)):
        _assert_same(port, traj, index=i)


@pytest.mark.parametrize("row", [2, DIVERGING, PER_AXIS])
def test_single_run_equals_the_engine(model, batch, row):
    _, traj = batch
    p = default_params(CFG, **SETS[row])
    with np.errstate(all="ignore"):
        port = ng.simulate_single(CFG, model, p)
    assert int(port["status"]) == (1 if row == DIVERGING else 0)
    _assert_same(port, jax.tree_util.tree_map(lambda a: a[row], traj))


def test_aero_build_up_equals_the_scipy_reference(model):
    # the port's own lookup and build-up against tests/test_aircraft_aero.py's reference
    sys.path.insert(0, str(ROOT / "tests"))
    import test_aircraft_aero as ta

    alpha, beta, hats, surfaces = ta._points(31)
    got = ng_gtm.aero_coefficients(model, alpha, beta, hats, surfaces, 1.0)
    ref = ta.reference(alpha, beta, hats, surfaces, CFG.damage_case)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    # and one combination at a time (the per-combination flavour's shapes)
    one = ng_gtm.aero_coefficients(model, alpha[5], beta[5], hats[5], surfaces[5], 1.0)
    np.testing.assert_allclose(one, ref[5], rtol=1e-12, atol=1e-12)


def test_port_refuses_what_it_does_not_implement(model):
    for update in ({"indirect": "lyapunov"}, {"actuator": "ideal"}, {"command": "multisine"}):
        with pytest.raises(ng.UnsupportedConfig):
            ng.check_supported(CFG.model_copy(update=update))
    with pytest.raises(ng.UnsupportedConfig, match="kp_q"):
        ng.simulate_single(CFG, model, default_params(CFG, kp_q=5.0))
