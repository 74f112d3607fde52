"""The metric observers (hafc_jax/metrics/, issue 17 item 4) on synthetic step sequences, against
NumPy reductions written here: what each accumulator counts (only while the run is ok, only in
the PE window), where a failure is stamped, how the end values are formed; and that every metric
is declared once, by its observer, and read from there by ``parameters`` and ``Metrics``."""

from __future__ import annotations

import ast
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax import parameters
from hafc_jax.closed_loop import Metrics
from hafc_jax.closed_loop import _loop as loop
from hafc_jax.closed_loop import _metrics as cm
from hafc_jax.metrics import METRICS, OBSERVERS, Step
from hafc_jax.metrics.bounds import BARRIER_START

ROOT = Path(__file__).resolve().parents[1] / "hafc_jax"
N, DT = 40, 0.01


def _sequence(seed=0):
    rng = np.random.default_rng(seed)
    omega_e = rng.normal(size=(N, 3))
    x = rng.normal(size=(N, 3)) * 0.1
    ePb = rng.normal(size=(N, 3))
    saturated = rng.random((N, 3)) < 0.2
    W = rng.normal(size=(N, 46, 3)) * np.linspace(0.1, 2.0, N)[:, None, None]
    Phi = rng.normal(size=(N, 7, 3))
    usage = rng.random(N) * 1.2
    in_window = ((np.arange(N) >= 5) & (np.arange(N) < 30)).astype(float)
    status = np.zeros(N, int)
    status[27:] = 1  # the run fails in step 26 (ok before it, not after)
    return omega_e, x, ePb, saturated, W, Phi, usage, in_window, status


def _observe_all(seq):
    omega_e, x, ePb, saturated, W, Phi, usage, in_window, status = seq
    acc = cm.init_accumulators()
    for k in range(N):
        sig = loop.Signals.zeros()._replace(
            omega_e=jnp.asarray(omega_e[k]), x=jnp.asarray(x[k]), ePb=jnp.asarray(ePb[k]),
            saturated=jnp.asarray(saturated[k]),
        )  # fmt: skip
        was_ok = jnp.asarray(status[k] == 0)
        now_ok = jnp.asarray(status[k + 1] == 0 if k + 1 < N else status[k] == 0)
        step = Step(sig=sig, W=jnp.asarray(W[k]), Phi=jnp.asarray(Phi[k]), was_ok=was_ok,
                    now_ok=now_ok, in_window=jnp.asarray(in_window[k]), t_next=(k + 1) * DT,
                    usage=jnp.asarray(usage[k]), dt=DT)  # fmt: skip
        acc = cm.observe(acc, step)
    return acc


def test_accumulators_count_only_while_ok_and_stamp_the_first_failure():
    seq = _sequence()
    omega_e, x, ePb, saturated, W, Phi, usage, in_window, status = seq
    acc = _observe_all(seq)
    ode = list(cm.ode_init())
    ode[[o.name for o in OBSERVERS].index("excitation")] = (jnp.asarray(1.1), jnp.asarray(2.2))
    ode = tuple(ode)
    m = cm.finalize(ode, acc, jnp.asarray(W[-1]), jnp.asarray(Phi[-1]), jnp.asarray(1, jnp.int32),
                    DT, jnp.asarray(jnp.nan))  # fmt: skip
    ok = status == 0
    win = ok & (in_window > 0)
    norms = np.sqrt((W**2).sum(axis=(1, 2)))
    np.testing.assert_array_equal(m.max_abs_error, np.abs(omega_e[ok]).max(axis=0))
    assert float(m.saturated_time_s) == pytest.approx(saturated[ok].any(axis=1).sum() * DT, 1e-15)
    assert float(m.failure_time_s) == pytest.approx(27 * DT, 1e-15)  # t_next of step 26
    np.testing.assert_allclose(m.weight_norm_peak, max(norms[ok].max(), norms[-1]), rtol=1e-14)
    np.testing.assert_allclose(m.weight_norm_final, norms[-1], rtol=1e-14)
    np.testing.assert_allclose(m.pe_gamma, np.abs(ePb[win]).max(axis=0), rtol=0)
    np.testing.assert_allclose(m.pe_gamma_norm, np.linalg.norm(ePb[win], axis=1).max(), 1e-14)
    assert float(m.bound_usage_peak) == usage[ok].max()
    barrier = (DT * np.maximum(usage[ok] - BARRIER_START, 0.0) ** 2).sum()
    np.testing.assert_allclose(m.bound_barrier, barrier, rtol=1e-13)
    assert int(m.status) == 1 and np.isnan(m.indirect_error)
    # the PE means divide the window integrals by the ok time inside the window: steps 5-26
    window = (in_window[ok] > 0).sum() * DT
    assert (in_window[ok] > 0).sum() == 22
    np.testing.assert_allclose(m.pe_alpha0, np.full(3, 1.1 / window), rtol=1e-15)
    np.testing.assert_allclose(m.pe_alpha1, np.full(3, 2.2 / window), rtol=1e-15)


def test_ode_parts_integrate_what_their_docstrings_say():
    # one evaluation of the observers' derivatives against the integrands by hand
    rng = np.random.default_rng(3)
    omega_e, surf, beta, theta = rng.normal(size=3), rng.normal(size=3), rng.normal(size=46), \
        rng.normal(size=7)  # fmt: skip
    hp = np.array([0.3, -0.2])
    states = list(cm.ode_init())
    names = [o.name for o in OBSERVERS]
    states[names.index("high_frequency")] = (jnp.asarray(hp), 0.0, 0.0)
    stage = cm.Stage(
        omega_e=jnp.asarray(omega_e),
        surf_dev=jnp.asarray(surf),
        in_window=1.0,
        hf_cutoff=10.0,
        beta_d=jnp.asarray(beta),
        Theta=jnp.asarray(theta),
    )
    d = dict(zip(names, cm.ode_derivative(tuple(states), stage), strict=True))
    np.testing.assert_array_equal(d["tracking"], omega_e**2)
    y = np.array([omega_e[1] - hp[0], surf[1] - hp[1]])
    np.testing.assert_allclose(d["high_frequency"][0], 10.0 * y, rtol=1e-15)
    np.testing.assert_allclose(d["high_frequency"][1:], y**2, rtol=1e-15)
    np.testing.assert_allclose(d["excitation"], [(beta**2).sum(), (theta**2).sum()], rtol=1e-14)
    np.testing.assert_array_equal(d["effort"], surf[1] ** 2)


def test_hf_fractions_divide_by_the_tracking_and_effort_integrals():
    names = [o.name for o in OBSERVERS]
    states = list(cm.ode_init())
    states[names.index("tracking")] = jnp.asarray([1.0, 4.0, 9.0])
    states[names.index("high_frequency")] = (jnp.zeros(2), 1.0, 0.5)
    states[names.index("effort")] = jnp.asarray(2.0)
    m = cm.finalize(tuple(states), cm.init_accumulators(), jnp.zeros((46, 3)), jnp.zeros((7, 3)),
                    jnp.asarray(0, jnp.int32), DT, jnp.asarray(jnp.nan))  # fmt: skip
    assert float(m.hf_fraction) == 0.25 and float(m.hf_fraction_elevator) == 0.25
    assert float(m.elevator_energy) == 2.0 and np.isinf(m.failure_time_s)


def test_every_metric_is_declared_once_by_its_observer():
    declared = [m.name for o in OBSERVERS for m in o.metrics]
    assert len(declared) == len(set(declared))
    assert tuple(declared) == Metrics._fields == tuple(METRICS) == tuple(parameters.METRICS)
    for name, m in METRICS.items():
        assert parameters.METRICS[name] == (m.units, m.long_name)
    # no metric's units or long name is written outside hafc_jax/metrics/: the first metric's
    # long name appears in no other source file
    text = METRICS["ise"].long_name
    others = [p for p in ROOT.rglob("*.py") if "metrics" not in p.parts and text in p.read_text()]
    assert others == []


def test_observer_files_import_no_jax_at_module_level():
    for p in (ROOT / "metrics").glob("*.py"):
        tree = ast.parse(p.read_text())
        for node in tree.body:
            if isinstance(node, ast.Import | ast.ImportFrom):
                mod = node.module if isinstance(node, ast.ImportFrom) else node.names[0].name
                assert not (mod or "").startswith(("jax", "numpy")), (p.name, mod)
