"""The flow-angle excursion metrics (hafc_jax/metrics/excursion.py, added by the "How to add a
metric" recipe of docs/design.md) against the saved history: with a sample at every step, the
largest |alpha - alpha_trim| and |beta - beta_trim| over the history's x, also for a run that
fails on a tight angle bound (the history is frozen at the last ok state, which is what the
observer counts up to)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import hafc_jax
from hafc_jax.closed_loop import STATUS_DIVERGED, default_params, load_config, simulate_batch

ROOT = Path(__file__).resolve().parents[1]


def test_excursion_peaks_are_the_history_maxima():
    hafc_jax.enable_x64()
    config = load_config(
        ROOT / "configs" / "linear_damaged_wing.toml",
        {"duration_s": 3.0, "save_every": 1, "direct": True},
        parse_strings=False,
    )
    base = default_params(config)
    n = 3
    params = base._replace(**{f: np.full(n, getattr(base, f)) for f in base._fields})
    params = params._replace(
        gamma_q=np.array([0.0, 100.0, 100.0]), bound_angle=np.array([0.7, 0.7, 2e-3])
    )
    traj = simulate_batch(config, params)
    m, x = traj.metrics, np.asarray(traj.history.x)
    assert list(np.asarray(m.status)) == [0, 0, STATUS_DIVERGED]
    assert x.shape[1] == config.duration_s / config.dt  # a sample at every step
    np.testing.assert_array_equal(m.alpha_excursion_peak, np.abs(x[:, :, 1]).max(axis=1))
    np.testing.assert_array_equal(m.beta_excursion_peak, np.abs(x[:, :, 2]).max(axis=1))
    assert 0 < float(m.alpha_excursion_peak[2]) <= 2e-3 < float(m.alpha_excursion_peak[0])
