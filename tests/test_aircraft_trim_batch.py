"""Batched trim and linearisation (issue 7 item 2): one compiled call for a grid of flight
conditions, each row equal to the single trim / linearisation of its condition, a condition that
cannot trim a per-row status that leaves its neighbours untouched.

Compile cost: one trim_batch and one linearize_batch compilation for N = 64 serve the whole
module (module-scoped fixtures; the second batch has the same shapes, and that it did not
recompile is checked); the 64 single trims reuse the one compiled ``trim``.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from hafc_jax.aircraft import (
    KT_TO_FPS,
    linearize,
    linearize_batch,
    load_gtm,
    trim,
    trim_batch,
)
from hafc_jax.aircraft.trim import _trim_batch

N = 64
FAILING_ROWS = (5, 40)  # replaced by 20 kt EAS, nominal aircraft (no trim exists there)


@pytest.fixture(scope="module")
def gtm():
    return load_gtm()


@pytest.fixture(scope="module")
def conditions():
    """64 conditions mixing EAS 80..140 kt, altitude 0..5000 ft and damage cases 0..6."""
    rng = np.random.default_rng(7)
    eas = rng.permutation(np.linspace(80.0, 140.0, N))
    altitude = rng.permutation(np.linspace(0.0, 5000.0, N))
    case = np.arange(N) % 7
    return eas, altitude, case


@pytest.fixture(scope="module")
def batch(gtm, conditions):
    trims = trim_batch(gtm, *conditions)
    return trims, linearize_batch(gtm, trims)


@pytest.fixture(scope="module")
def singles(gtm, conditions):
    out = []
    for e, a, k in zip(*conditions, strict=True):
        tr = trim(gtm, float(e), float(a), int(k))
        out.append((tr, linearize(gtm, tr)))
    return out


@pytest.fixture(scope="module")
def with_failures(gtm, conditions, batch):
    eas, altitude, case = (np.array(c) for c in conditions)
    for i in FAILING_ROWS:
        eas[i], case[i] = 20.0, 0
    before = _trim_batch._cache_size()
    trims = trim_batch(gtm, eas, altitude, case)
    recompiled = _trim_batch._cache_size() != before
    return trims, linearize_batch(gtm, trims), recompiled


def _row(tree, i):
    return jax.tree.map(lambda x: np.asarray(x)[i], tree)


def test_every_condition_trims(batch, conditions):
    trims, _ = batch
    assert np.asarray(trims.converged).shape == (N,)
    assert np.all(np.asarray(trims.converged))
    assert np.max(np.abs(np.asarray(trims.residual))) < 1e-8
    np.testing.assert_array_equal(np.asarray(trims.eas_kt), conditions[0])
    np.testing.assert_array_equal(np.asarray(trims.damage_case), conditions[2])
    # the batch does span the cases and the envelope asked for
    assert set(np.asarray(trims.damage_case).tolist()) == set(range(7))
    assert 80.0 <= np.min(conditions[0]) and np.max(conditions[0]) == 140.0


def test_each_row_is_the_single_trim(batch, singles):
    trims, _ = batch
    for i, (single, _) in enumerate(singles):
        row = _row(trims, i)
        assert bool(single.converged)
        for got, want in zip(
            jax.tree.leaves((row.state, row.controls)),
            jax.tree.leaves((single.state, single.controls)),
            strict=True,
        ):
            np.testing.assert_allclose(got, np.asarray(want), rtol=1e-10, atol=1e-10, err_msg=i)
        assert int(row.iterations) == int(single.iterations), i


def test_each_row_is_the_single_linearisation(batch, singles):
    _, lins = batch
    for i, (_, single) in enumerate(singles):
        row = _row(lins, i)
        for name, got, want in zip(single._fields, row, single, strict=True):
            want = np.asarray(want)
            scale = np.max(np.abs(want))
            assert np.max(np.abs(got - want)) <= 1e-10 * scale, (i, name)


def test_a_condition_that_cannot_trim_is_a_row_status(batch, with_failures):
    trims, lins = batch
    failed, failed_lins, recompiled = with_failures
    assert not recompiled  # same N: the compiled batch is reused
    converged = np.asarray(failed.converged)
    assert not np.any(converged[list(FAILING_ROWS)])
    assert np.all(np.delete(converged, FAILING_ROWS))
    assert np.all(np.asarray(failed.iterations)[list(FAILING_ROWS)] == 60)  # ran to max_iter
    # the neighbours are untouched: bit for bit the rows of the batch without the failures
    keep = np.setdiff1d(np.arange(N), FAILING_ROWS)
    for got, want in zip(jax.tree.leaves(failed), jax.tree.leaves(trims), strict=True):
        np.testing.assert_array_equal(np.asarray(got)[keep], np.asarray(want)[keep])
    for got, want in zip(failed_lins, lins, strict=True):
        np.testing.assert_array_equal(np.asarray(got)[keep], np.asarray(want)[keep])


def test_failing_row_is_the_single_failed_trim(gtm, conditions, with_failures):
    # the single trim fails there too, after the same 60 iterations (an unconverged Newton path
    # is not compared digit by digit: batched and single LU solves differ in the last bits and
    # 60 non-contracting steps amplify that)
    failed, _, _ = with_failures
    for i in FAILING_ROWS:
        single = trim(gtm, 20.0, float(conditions[1][i]), 0)
        assert not bool(single.converged)
        assert int(single.iterations) == int(np.asarray(failed.iterations)[i])


def test_batch_broadcasts_a_scalar_condition_and_rejects_a_grid(gtm, batch, conditions):
    # a scalar altitude serves every row (same N: same compiled function)
    eas, _, case = conditions
    before = _trim_batch._cache_size()
    flat = trim_batch(gtm, eas, 1000.0, case)
    assert _trim_batch._cache_size() == before
    assert np.all(np.asarray(flat.altitude_ft) == 1000.0)
    assert np.all(np.asarray(flat.converged))
    # TAS from EAS at each row's altitude (sanity of the per-row atmosphere)
    ratio = np.asarray(flat.tas) / (eas * KT_TO_FPS)
    assert np.all((ratio > 1.0) & (ratio < 1.02))
    with pytest.raises(ValueError, match=r"shape \(N,\)"):
        trim_batch(gtm, np.full((2, 2), 100.0), 1000.0, 0)


def test_start_throttle_clears_ram_drag_at_high_speed(gtm):
    # 35% throttle gives zero net thrust (clipped) above ~135 kt EAS: a singular Newton
    # Jacobian from that start; the trim starts from the first throttle with net thrust
    tr = trim(gtm, 140.0, 3730.0, 3)
    assert bool(tr.converged)
    assert float(tr.controls.throttle_pct[0]) == pytest.approx(81.1, abs=0.1)
