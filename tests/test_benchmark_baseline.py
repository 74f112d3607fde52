"""The NumPy port's linear plant (tests/reference/numpy_port/linear.py) computes what the package
computes:
its metrics and final weights equal hafc_jax.closed_loop.simulate / simulate_batch to ~1e-9
relative on a short horizon, so the benchmark's speed ratio compares like with like.

configs/linear_damaged_wing.toml with linear_model = "nasa_synthetic" (no GTM trim: the test
stays fast); benchmarks/sweep_throughput.py repeats the check on the GTM-linearised matrices.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from hafc_jax.closed_loop import (
    default_params,
    load_config,
    simulate,
    simulate_batch,
    stack_params,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "reference"))
import numpy_port as nb  # noqa: E402  (one port, its plant switched by the config)
from numpy_port import linear as nb_linear  # noqa: E402

CFG = load_config(
    ROOT / "configs" / "linear_damaged_wing.toml",
    {"linear_model": "nasa_synthetic", "duration_s": 2.0},
)
RTOL = 1e-9


def _assert_same(port: dict, traj, index=None):
    for name, v in port.items():
        ref = traj.final.W if name == "W" else getattr(traj.metrics, name)
        ref = np.asarray(ref) if index is None else np.asarray(ref)[index]
        v = np.asarray(v) if index is None else np.asarray(v)[index]
        if name in ("status",):
            np.testing.assert_array_equal(v, ref, err_msg=name)
            continue
        scale = max(float(np.max(np.abs(ref[np.isfinite(ref)]), initial=0.0)), 1e-300)
        np.testing.assert_allclose(v, ref, rtol=RTOL, atol=RTOL * scale, err_msg=name)


@pytest.fixture(scope="module")
def model():
    return nb.port_model(CFG)


def test_single_run_equals_simulate(model):
    p = default_params(CFG, gamma=1e3, mu=0.1)
    port = nb.simulate_single(CFG, model, p)
    traj = simulate(CFG, p)
    assert float(np.asarray(traj.metrics.ise[1])) > 0
    assert np.max(np.abs(port["W"])) > 0  # the law adapted: the comparison is not trivial
    _assert_same(port, traj)


def test_vectorised_equals_simulate_batch(model):
    sets = [
        default_params(CFG, gamma=0.0),
        default_params(CFG, gamma=1e3, mu=0.1, damage_case=0, doublet_amplitude=0.08),
        default_params(CFG, gamma=1e8),  # diverges: status and freeze must agree too
    ]
    pb = stack_params(sets)
    port = nb.simulate_vectorised(CFG, model, pb)
    traj = simulate_batch(CFG, pb)
    np.testing.assert_array_equal(port["status"], [0, 0, 1])
    for i in range(len(sets)):
        _assert_same(port, traj, index=i)


def test_port_refuses_what_it_does_not_implement():
    with pytest.raises(nb.UnsupportedConfig):
        nb.port_model(CFG.model_copy(update={"indirect": "rls"}))
    with pytest.raises(nb.UnsupportedConfig):
        nb_linear._as_batch(default_params(CFG, delay_s=0.01), ())


def test_the_port_switches_on_the_configs_plant():
    gtm = load_config(ROOT / "configs" / "gtm_damaged_wing.toml")
    from numpy_port import gtm as nb_gtm

    assert nb.plant_of(CFG) is nb_linear and nb.plant_of(gtm) is nb_gtm
    eff = CFG.model_copy(update={"plant": "effectiveness"})
    with pytest.raises(nb.UnsupportedConfig, match="no plant 'effectiveness'"):
        nb.port_model(eff)
