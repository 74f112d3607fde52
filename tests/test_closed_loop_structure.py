"""Issue 7: one static structure, one parameter pytree.

- configs that differ only in numbers (a learning rate, Kp, the flight condition, a bound, an
  actuator number) share one compiled function, and each number still changes the run;
- jax.grad of the pitch ISE with respect to Kp on the GTM against central differences;
- sweeps over (Kp, Gamma) and (damage case, Gamma) on the GTM in one compiled batch each, every
  run in its own trim, equal to the single runs;
- batched trims of new conditions in one call equal the single trim (aircraft.trim) to 1e-10;
- a condition that does not trim is a per-run status;
- importing the package changes no global state.
"""

import subprocess
import sys

import jax
import numpy as np
import pytest

from hafc_jax import aircraft
from hafc_jax.closed_loop import (
    STATUS_OK,
    STATUS_TRIM_FAILED,
    compiled,
    compiled_batch,
    condition_numbers,
    default_params,
    make_config,
    resolve,
    simulate,
    simulate_batch,
    stack_params,
    structure,
)

LIN = dict(
    plant="linear", linear_model="gtm", eas_kt=100.0, altitude_ft=1000.0, direct=True,
    kp=(12.0,) * 3, ki=(36.0,) * 3, duration_s=1.0, save_every=10, gamma=100.0,
    doublet_start_s=0.1, doublet_half_period_s=0.4,
)  # fmt: skip
GTM = dict(
    plant="gtm", eas_kt=100.0, altitude_ft=1000.0, direct=True, kp=(12.0,) * 3, ki=(36.0,) * 3,
    direct_basis_gain=0.8, duration_s=1.0, save_every=10, doublet_start_s=0.1,
    doublet_half_period_s=0.4,
)  # fmt: skip


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.max(np.where(same, 0.0, np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def _metrics_close(a, b, tol=1e-10):
    for name, v in b._asdict().items():
        assert _rel(getattr(a, name), v) < tol, name


def test_numbers_never_recompile_and_still_matter():
    base = make_config(LIN)
    variants = [
        {"gamma": 500.0},
        {"kp": (10.0, 12.0, 14.0), "ki": (30.0, 36.0, 40.0), "ref_a": (2.5, 2.0, 1.5)},
        {"eas_kt": 110.0, "altitude_ft": 2000.0},
        {"damage_case": 2},
        {"bound_rate": 4.0, "position_limit": (0.3, 0.4, 0.4), "actuator_tau_s": 0.03},
        {"doublet_amplitude": 0.03, "doublet_start_s": 0.2, "hf_cutoff_factor": 4.0},
    ]
    configs = [make_config({**LIN, **v}) for v in variants]
    assert all(structure(c) == structure(base) for c in configs)
    fn = compiled(base)
    ref = simulate(base, default_params(base))
    n0 = fn._cache_size()
    for v, c in zip(variants, configs, strict=True):
        m = simulate(c, default_params(c)).metrics
        assert int(m.status) == STATUS_OK, v
        # the number reached the run (the compiled function did not keep the first one)
        assert _rel(m.ise, ref.metrics.ise) > 1e-8, v
    assert fn._cache_size() == n0 == 1
    # what is structural does give another structure (and so its own compiled function)
    for key, value in (("duration_s", 2.0), ("dt", 0.005), ("indirect", "rls"), ("plant", "gtm")):
        assert structure(make_config({**LIN, key: value})) != structure(base), key


@pytest.fixture(scope="module")
def gtm_cfg():
    return make_config(GTM)


def test_grad_of_pitch_ise_wrt_kp_on_the_gtm_matches_central_differences(gtm_cfg):
    cfg = gtm_cfg

    def ise(k):
        return simulate(cfg, default_params(cfg, gamma=1e3, kp_q=k)).metrics.ise[1]

    k0, h = 12.0, 1e-3
    grad = float(jax.grad(ise)(jax.numpy.asarray(k0)))
    fd = (float(ise(k0 + h)) - float(ise(k0 - h))) / (2 * h)
    assert grad != 0.0
    assert abs(grad - fd) < 1e-6 * abs(fd), (grad, fd)


def test_kp_by_gamma_sweep_on_the_gtm_in_one_batch_equals_single_runs(gtm_cfg):
    cfg = gtm_cfg
    points = [(k, g) for k in (8.0, 12.0, 16.0) for g in (0.0, 1e3)]
    batch = simulate_batch(
        cfg, stack_params([default_params(cfg, kp=k, gamma=g) for k, g in points])
    )
    assert compiled_batch(cfg)._cache_size() == 1
    ise = np.asarray(batch.metrics.ise)[:, 1]
    assert np.all(np.asarray(batch.metrics.status) == STATUS_OK)
    assert len(set(np.round(ise, 14))) == len(points)  # every (Kp, Gamma) is its own run
    for i, (k, g) in enumerate(points):
        single_cfg = make_config({**GTM, "kp": (k, k, k), "gamma": g})
        single = simulate(single_cfg, default_params(single_cfg)).metrics
        _metrics_close(jax.tree_util.tree_map(lambda a, i=i: a[i], batch.metrics), single)


def test_damage_case_by_gamma_sweep_on_the_gtm_each_run_in_its_own_trim(gtm_cfg):
    cfg = gtm_cfg
    points = [(k, g) for k in (0, 1, 4) for g in (0.0, 1e3)]
    ps = stack_params([default_params(cfg, damage_case=k, gamma=g) for k, g in points])
    batch = simulate_batch(cfg, ps)
    assert np.all(np.asarray(batch.metrics.status) == STATUS_OK)
    gtm = aircraft.load_gtm()
    for i, (k, g) in enumerate(points):
        single_cfg = make_config({**GTM, "damage_case": k, "gamma": g})
        single = simulate(single_cfg, default_params(single_cfg)).metrics
        _metrics_close(jax.tree_util.tree_map(lambda a, i=i: a[i], batch.metrics), single)
        # the run started in the trim of its own case (NASA-matched aircraft.trim)
        tr = aircraft.trim(gtm, 100.0, 1000.0, k)
        start = resolve(single_cfg, default_params(single_cfg)).plant.initial_state
        for a, b in zip(*map(jax.tree_util.tree_leaves, (start, tr.state)), strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-12)
    # undamaged, rudder lost (1) and wing tip lost (4) trims differ: so do the runs
    ise0 = np.asarray(batch.metrics.ise)[0::2, 1]
    assert len(set(np.round(ise0, 14))) == 3


def test_batched_condition_numbers_equal_single_trims():
    # 64 new conditions: one trim_batch/linearize_batch call of N = 64 (the size the aircraft's
    # own batch test compiles, so the suite compiles it once); every 8th row against the
    # single trim and linearisation
    s = structure(make_config(GTM))
    rng = np.random.default_rng(7)
    eas = np.round(rng.uniform(82.0, 138.0, 64), 3)
    alt = np.round(rng.uniform(0.0, 4900.0, 64), 1)
    case = np.arange(64) % 7
    cn = condition_numbers(s, eas, alt, case)
    assert np.all(cn.converged)
    gtm = aircraft.load_gtm()
    for i in range(0, 64, 8):
        trd = aircraft.trim(gtm, eas[i], alt[i], int(case[i]))
        lind = aircraft.linearize(gtm, trd)
        np.testing.assert_allclose(cn.damaged.surfaces[i], trd.controls.surfaces, atol=1e-10)
        np.testing.assert_allclose(cn.damaged.alpha[i], trd.alpha, atol=1e-10)
        np.testing.assert_allclose(cn.damaged.throttle_pct[i], trd.controls.throttle_pct, atol=1e-8)
        scale = np.max(np.abs(np.asarray(lind.A)))
        np.testing.assert_allclose(cn.A_damaged[i], lind.A, rtol=0, atol=1e-10 * scale)


def test_a_condition_that_does_not_trim_is_a_status_of_its_run():
    cfg = make_config(LIN)
    ps = stack_params([default_params(cfg), default_params(cfg, eas_kt=20.0)])
    m = simulate_batch(cfg, ps).metrics
    assert int(m.status[0]) == STATUS_OK
    assert int(m.status[1]) == STATUS_TRIM_FAILED
    single = simulate(cfg, default_params(cfg)).metrics
    _metrics_close(jax.tree_util.tree_map(lambda a: a[0], m), single)


def test_importing_the_package_changes_no_global_state():
    code = (
        "import jax, hafc_jax, hafc_jax.closed_loop, hafc_jax.analysis, hafc_jax.sweep;"
        "print(jax.config.jax_enable_x64)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
    # and the closed loop refuses to run in float32 by accident
    code = (
        "import hafc_jax.closed_loop as c\n"
        "cfg = c.make_config({'linear_model': 'nasa_synthetic'})\n"
        "try:\n    c.simulate(cfg, c.default_params(cfg))\n"
        "except c.ConfigError as e:\n    print('refused:', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "refused: JAX is in float32" in out.stdout, out.stdout + out.stderr
