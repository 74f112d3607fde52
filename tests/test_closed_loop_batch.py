"""Batched runs equal single runs, no retrace on new values, jit equals no-jit, divergence is
data, grad through the closed loop."""

import jax
import numpy as np
import pytest

from hafc_jax.closed_loop import (
    STATUS_OK,
    compiled_batch,
    default_params,
    make_config,
    simulate,
    simulate_batch,
    stack_params,
)

CFG = make_config(
    dict(linear_model="nasa_synthetic", direct=True, indirect="rls", duration_s=6.0, save_every=20)
)


def _params(gamma, r, amp, delay, seed=0, noise=0.0):
    return default_params(
        CFG, gamma=gamma, r=r, doublet_amplitude=amp, delay_s=delay, seed=seed, gyro_noise_std=noise
    )


SETS = [
    _params(10.0, 1.0, 0.05, 0.0),
    _params(300.0, 100.0, 0.08, 0.03, seed=3, noise=1e-3),
    _params(1e8, 10.0, 0.05, 0.0),  # absurd learning rate: must fail on its own
    _params(1e3, 1e3, 0.02, 0.1),
]


@pytest.fixture(scope="module")
def batch():
    return simulate_batch(CFG, stack_params(SETS))


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    both_nan = np.isnan(a) & np.isnan(b)
    scale = np.maximum(np.abs(b), 1e-300)
    with np.errstate(invalid="ignore"):
        return np.where(both_nan | (a == b), 0.0, np.abs(a - b) / scale)


def test_batch_equals_single_runs(batch):
    for i, p in enumerate(SETS):
        single = simulate(CFG, p)
        for name, v in single.metrics._asdict().items():
            bv = getattr(batch.metrics, name)[i]
            assert np.max(_rel(bv, v)) < 1e-10, name


def test_divergence_is_data_and_does_not_poison_neighbours(batch):
    m = batch.metrics
    st = np.asarray(m.status)
    assert st[2] != STATUS_OK and np.all(st[[0, 1, 3]] == STATUS_OK)
    for name, v in m._asdict().items():
        if name not in ("indirect_error", "failure_time_s"):
            assert np.all(np.isfinite(np.asarray(v))), name
    assert np.isfinite(float(m.failure_time_s[2])) and np.isinf(float(m.failure_time_s[0]))
    assert np.all(np.isfinite(np.asarray(batch.history.omega)))


def test_second_batch_of_new_values_does_not_retrace(batch):
    fn = compiled_batch(CFG)
    n0 = fn._cache_size()
    new = [_params(g, 5.0, 0.04, 0.05, seed=7) for g in (1.0, 2.0, 3.0, 4.0)]
    simulate_batch(CFG, stack_params(new))
    assert fn._cache_size() == n0 == 1


def test_jit_equals_no_jit():
    cfg = CFG.model_copy(update=dict(duration_s=0.4, save_every=5))
    p = _params(300.0, 100.0, 0.08, 0.03, seed=3, noise=1e-3)
    a = simulate(cfg, p).metrics
    with jax.disable_jit():
        b = simulate(cfg, p, jit=False).metrics
    for name, v in a._asdict().items():
        assert np.max(_rel(getattr(b, name), v)) < 1e-10, name


def test_save_every_samples_the_history_only(batch):
    """The metrics do not depend on ``save_every`` (the history's sampling), byte for byte: the
    tuner's check reads the metrics of its undelayed run from the delay checks' program
    (save_every = 1), a different compiled program from the sweep's. Rows with a delay, noise
    and a diverging rate included."""
    fine = simulate_batch(CFG.model_copy(update=dict(save_every=1)), stack_params(SETS))
    assert fine.history.t.shape[1] == 20 * batch.history.t.shape[1]
    for name, v in batch.metrics._asdict().items():
        np.testing.assert_array_equal(np.asarray(getattr(fine.metrics, name)), np.asarray(v), name)


def test_stack_params_takes_traced_leaves():
    # concrete leaves are stacked in NumPy; traced ones (a user's jit or grad over the rates)
    # still stack
    def stacked_gamma(g):
        return stack_params(
            [default_params(CFG, gamma=g), default_params(CFG, gamma=2 * g)]
        ).gamma_q

    np.testing.assert_array_equal(np.asarray(jax.jit(stacked_gamma)(3.0)), [3.0, 6.0])
    np.testing.assert_array_equal(np.asarray(jax.grad(lambda g: stacked_gamma(g).sum())(3.0)), 3.0)


def test_large_delay_diverges_alone():
    cfg = make_config(
        dict(linear_model="nasa_synthetic", direct=True, duration_s=8.0, save_every=20,
             delay_max_s=0.5)
    )  # fmt: skip
    ps = stack_params([default_params(cfg, gamma=1e3, delay_s=d) for d in (0.0, 0.45)])
    m = simulate_batch(cfg, ps).metrics
    assert int(m.status[0]) == STATUS_OK and int(m.status[1]) != STATUS_OK
    assert np.all(np.isfinite(np.asarray(m.ise)))


def test_grad_of_pitch_ise_wrt_gamma_matches_finite_difference():
    cfg = make_config(dict(linear_model="nasa_synthetic", direct=True, duration_s=5.0))

    def ise(g):
        return simulate(cfg, default_params(cfg, gamma=g)).metrics.ise[1]

    g0, h = 100.0, 1e-3
    grad = float(jax.grad(ise)(jax.numpy.asarray(g0)))
    fd = (float(ise(g0 + h)) - float(ise(g0 - h))) / (2 * h)
    assert grad != 0.0
    assert abs(grad - fd) < 1e-5 * abs(fd), (grad, fd)
