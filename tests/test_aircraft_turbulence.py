"""Dryden turbulence (aircraft/turbulence.py; issue 20 item 4): the filters against the
MIL-F-8785C spectra, a long realisation's power spectra against them within the statistics of
its length, and the closed loop with gusts: reproducible by seed in any batch, and with zero
intensity the same bytes as the program without turbulence."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import welch

from hafc_jax.aircraft import turbulence as tb
from hafc_jax.closed_loop import (
    ConfigError,
    default_params,
    make_config,
    simulate_batch,
    stack_params,
)
from hafc_jax.parameters import TURBULENCE_KT

V, H, W20, SPAN = 170.0, 1000.0, 30.0, 6.849  # ft/s, ft, kt, ft (about the GTM T2 at 100 kt)


def _mil_spectra(w, V, h, w20, b):
    """MIL-F-8785C's Dryden forms written out here (low altitude, h in ft, W20 in kt)."""
    f = 0.177 + 0.000823 * h
    Lw, Luv = h, h / f**1.2
    sw = 0.1 * w20 * 1.6878098571011957
    suv = sw / f**0.4
    pu = suv**2 * 2 * Luv / (np.pi * V) / (1 + (Luv * w / V) ** 2)
    x = (Luv * w / V) ** 2
    pv = suv**2 * Luv / (np.pi * V) * (1 + 3 * x) / (1 + x) ** 2
    x = (Lw * w / V) ** 2
    pw = sw**2 * Lw / (np.pi * V) * (1 + 3 * x) / (1 + x) ** 2
    pp = (
        sw**2
        / (V * Lw)
        * 0.8
        * (np.pi * Lw / (4 * b)) ** (1 / 3)
        / (1 + (4 * b * w / (np.pi * V)) ** 2)
    )
    return np.stack([pu, pv, pw, pp]), np.array([suv, suv, sw])


def test_filters_give_the_standards_spectra():
    d = tb.dryden(V, H, W20, SPAN)
    A, B, C = (np.asarray(x) for x in d)
    w = np.logspace(-3, 3, 61)
    H_ = np.stack([C @ np.linalg.solve(1j * wi * np.eye(6) - A, B) for wi in w])
    got = np.stack([np.abs(H_[:, k, k]) ** 2 / np.pi for k in range(4)])
    want, _ = _mil_spectra(w, V, H, W20, SPAN)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(tb.spectra(w, V, H, W20, SPAN)), want, rtol=1e-12)
    off = H_.copy()
    off[:, np.arange(4), np.arange(4)] = 0
    assert np.max(np.abs(off)) == 0  # each gust from its own noise


@functools.cache
def _realisation(n=2**18, dt=0.01, seed=3):
    """The filters driven by unit-intensity white noise held over each step (variance 1/dt),
    as the closed loop drives them, integrated exactly over each step (zero-order hold)."""
    A, B, C = (np.asarray(x) for x in tb.dryden(V, H, W20, SPAN))
    M = expm(np.block([[A, B], [np.zeros((4, 10))]]) * dt)
    Ad, Bd = M[:6, :6], M[:6, 6:]
    noise = np.random.default_rng(seed).standard_normal((n, 4)) / np.sqrt(dt)
    x = np.zeros(6)
    out = np.empty((n, 4))
    for k in range(n):
        out[k] = C @ x
        x = Ad @ x + Bd @ noise[k]
    return out[2000:], dt  # past the start-up transient


def test_a_long_realisation_has_the_standards_spectra_and_intensities():
    g, dt = _realisation()
    f, P = welch(g.T, fs=1 / dt, nperseg=8192)
    w, Phi = 2 * np.pi * f, P / (2 * np.pi)  # one-sided per rad/s
    want, sigma = _mil_spectra(w, V, H, W20, SPAN)
    n_seg = 2 * g.shape[0] // 8192 - 1
    edges = np.logspace(np.log10(0.3), np.log10(30.0), 9)  # bands well inside 1/(5 dt)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (w >= lo) & (w < hi)
        ratio = Phi[:, sel].mean(-1) / want[:, sel].mean(-1)
        # Welch's estimate: each bin ~ chi^2 with ~n_seg degrees of freedom; 5 sigma of the band
        tol = 5.0 / np.sqrt(n_seg * sel.sum())
        assert np.all(np.abs(ratio - 1) < tol), (lo, hi, ratio, tol)
    T = g.shape[0] * dt
    for k in range(3):  # sigma_u, sigma_v, sigma_w: the variance's relative error ~ sqrt(2 tc/T)
        tc = (1000.0 if k < 2 else H) / V
        assert abs(np.std(g[:, k]) / sigma[k] - 1) < 4 * np.sqrt(2 * tc / T), k


def _gtm(**kw):
    return make_config({"plant": "gtm", "damage_case": 4, "eas_kt": 100.0, "duration_s": 1.5,
                        "turbulence": "dryden", **kw})  # fmt: skip


def test_the_same_seed_gives_the_same_run_in_any_batch():
    cfg = _gtm()

    def batch(rows):
        ps = [default_params(cfg, turbulence_w20_kt=w, seed=s) for w, s in rows]
        return np.asarray(simulate_batch(cfg, stack_params(ps, cfg)).metrics.ise)

    a = batch([(30.0, 1), (30.0, 2), (30.0, 1), (45.0, 1)])
    b = batch([(45.0, 7), (30.0, 1), (0.0, 1), (30.0, 2)])
    assert np.array_equal(a[0], a[2]) and np.array_equal(a[0], b[1])  # same seed, same bytes
    assert np.array_equal(a[1], b[3])
    assert not np.array_equal(a[0], a[1])  # another seed, other gusts
    assert np.all(a[3] > a[0])  # severe against moderate with the same noise: more error


def test_zero_intensity_is_the_program_without_turbulence():
    off = make_config({"plant": "gtm", "damage_case": 4, "eas_kt": 100.0, "duration_s": 1.5})
    on = _gtm()
    a = simulate_batch(off, stack_params([default_params(off)], off)).metrics
    b = simulate_batch(on, stack_params([default_params(on)], on)).metrics
    for name in a._fields:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert np.array_equal(x, y, equal_nan=True), name


@pytest.mark.parametrize(
    "kw, words",
    [
        ({"plant": "linear", "turbulence": "dryden"}, "needs plant = 'gtm'"),
        ({"plant": "gtm", "turbulence": "dryden", "altitude_ft": 5000.0}, "altitude_ft in"),
        ({"plant": "gtm", "turbulence_w20_kt": 15.0}, "needs turbulence = 'dryden'"),
    ],
)
def test_bad_turbulence_configs_say_what_is_wrong(kw, words):
    with pytest.raises(ConfigError, match=words):
        make_config(kw)


def test_a_swept_altitude_outside_the_model_is_refused():
    from hafc_jax.closed_loop import check_params

    cfg = _gtm()
    with pytest.raises(ConfigError, match="outside"):
        check_params(stack_params([default_params(cfg, altitude_ft=h) for h in (500.0, 3000.0)],
                                  cfg), cfg)  # fmt: skip


def test_intensity_words():
    assert _gtm(turbulence_w20_kt="severe").turbulence_w20_kt == 45.0
    assert TURBULENCE_KT == {"light": 15.0, "moderate": 30.0, "severe": 45.0}  # W20, kt
