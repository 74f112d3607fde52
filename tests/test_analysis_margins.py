"""Batched margins against python-control's stability_margins (and MATLAB's allmargin example)."""

import time
import warnings

import control
import numpy as np
import pytest

from hafc_jax.analysis import loop_direct, loop_indirect, loop_plant_input, margins
from hafc_jax.analysis.margins import margins_flagged

D = 6


def _random_systems(n, seed, D=D):
    rng = np.random.default_rng(seed)
    nums, dens, stable = np.zeros((n, D + 1)), np.zeros((n, D + 1)), np.zeros(n, bool)
    for i in range(n):
        nd = rng.integers(1, D + 1)
        nn = rng.integers(0, nd + 1)
        poles = rng.normal(size=nd) * rng.choice([0.3, 1.0, 3.0])
        if i % 2 == 0:
            poles = -np.abs(poles) - 0.05  # open-loop stable
        den = np.real(np.poly(poles)) if i % 4 < 2 else np.r_[1.0, 2 * rng.normal(size=nd)]
        nums[i, D - nn :] = rng.normal(size=nn + 1) * 10 ** rng.uniform(-1, 2)
        dens[i, D - nd :] = den
        stable[i] = np.all(np.roots(den + np.r_[np.zeros(nd - nn), nums[i, D - nn :]]).real < 0)
    return nums, dens, stable


def _reference(num, den):
    """python-control's margins, and the allmargin delay margin from its returnall values."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys = control.tf(np.trim_zeros(num, "f"), np.trim_zeros(den, "f"))
        gm, pm, _, wpc, wgc, _ = control.stability_margins(sys)
        _, pms, _, _, wcs, _ = control.stability_margins(sys, returnall=True)
    dms = np.remainder(pms, 360.0) * np.pi / 180.0 / wcs
    dm, wdm = (dms.min(), wcs[np.argmin(dms)]) if dms.size else (np.inf, np.nan)
    return np.array([gm, pm, dm, wpc, wgc, wdm], float), np.sort(wcs)


def _rel(a, b):
    both_nan = np.isnan(a) & np.isnan(b)
    same_inf = np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b))
    with np.errstate(all="ignore"):
        r = np.abs(a - b) / np.maximum(np.abs(b), 1e-300)
    return np.where(both_nan | same_inf, 0.0, np.where(b == 0, np.abs(a), r))


def _check(nums, dens):
    m = margins(nums, dens)
    ours = np.stack([np.asarray(getattr(m, f)) for f in (
        "gain_margin", "phase_margin_deg", "delay_margin_s", "phase_crossover_freq",
        "gain_crossover_freq", "delay_margin_freq")], -1)  # fmt: skip
    worst = 0.0
    for i in range(nums.shape[0]):
        ref, wcs = _reference(nums[i], dens[i])
        err = _rel(ours[i], ref)
        assert np.all(err <= 1e-6), (i, nums[i], dens[i], ours[i], ref)
        all_ours = np.asarray(m.gain_crossover_freqs_all[i])
        np.testing.assert_allclose(all_ours[~np.isnan(all_ours)], wcs, rtol=1e-6)
        worst = max(worst, err.max())
    return worst, np.asarray(m.closed_loop_stable)


def test_random_systems_match_python_control():
    nums, dens, stable = _random_systems(400, seed=2007)
    assert 50 < stable.sum() < 350  # both closed-loop stable and unstable systems
    worst, ours_stable = _check(nums, dens)
    np.testing.assert_array_equal(ours_stable, stable)
    assert worst < 1e-6


@pytest.mark.parametrize("mu", [0.0, 10.0])
def test_paper_direct_law_loops_match_python_control(mu):
    gam = np.logspace(-1, 4, 12)
    for kp, ki in [(2.0, 2.0), (1.0, 0.5)]:
        num, den = loop_direct(kp, ki, gam, mu, 1.0, 1.0)
        _check(np.asarray(num), np.asarray(den))
    num, den = loop_indirect(2.0, 2.0, gam * 100, 100.0, 1.0)
    _check(np.asarray(num), np.asarray(den))
    num, den = loop_plant_input(2.0, 2.0, gam, gam * mu)
    _check(np.asarray(num), np.asarray(den))


def test_matlab_allmargin_example():
    # MATLAB allmargin documentation: L = 25/(s^3 + 10 s^2 + 10 s + 10)
    m = margins(np.array([[25.0]]), np.array([[1.0, 10.0, 10.0, 10.0]]))
    np.testing.assert_allclose(float(m.gain_margin[0]), 3.6, rtol=1e-4)
    np.testing.assert_allclose(float(m.phase_crossover_freq[0]), 3.1623, rtol=1e-4)
    np.testing.assert_allclose(float(m.phase_margin_deg[0]), 29.1104, rtol=1e-5)
    np.testing.assert_allclose(float(m.gain_crossover_freq[0]), 1.7844, rtol=1e-4)
    np.testing.assert_allclose(float(m.delay_margin_s[0]), 0.2847, rtol=2e-4)
    assert bool(m.closed_loop_stable[0])


def test_no_crossover_conventions():
    m = margins(np.array([[0.5], [2.0]]), np.array([[1.0, 1.0], [0.0, 1.0]]))  # |L| < 1; L = 2
    assert np.isinf(m.gain_margin).all() and np.isnan(m.phase_crossover_freq).all()
    assert np.isinf(m.phase_margin_deg).all() and np.isnan(m.gain_crossover_freq).all()
    assert np.isinf(m.delay_margin_s).all() and np.isnan(m.delay_margin_freq).all()


def test_delay_margin_is_min_over_crossovers_not_at_min_pm():
    # Two gain crossovers; pick one where the smaller PM sits at the lower frequency
    rng = np.random.default_rng(5)
    found = 0
    for _ in range(2000):
        den = np.r_[1.0, rng.uniform(0.1, 3, 4)]
        num = np.r_[rng.normal(size=3)] * 10 ** rng.uniform(-1, 2)
        num = np.r_[0.0, 0.0, num]
        _, pms, _, _, wcs, _ = control.stability_margins(control.tf(num[2:], den), returnall=True)
        if len(wcs) < 2:
            continue
        dms = np.remainder(pms, 360) * np.pi / 180 / wcs
        if np.argmin(np.abs(pms)) != np.argmin(dms):
            m = margins(num[None], den[None])
            np.testing.assert_allclose(float(m.delay_margin_s[0]), dms.min(), rtol=1e-6)
            assert abs(float(m.delay_margin_s[0]) - dms[np.argmin(np.abs(pms))]) > 1e-6
            found += 1
            if found == 3:
                break
    assert found >= 1


def test_batch_of_1e5_in_one_call():
    n = 100_000
    rng = np.random.default_rng(1)
    den = np.concatenate([np.ones((n, 1)), rng.uniform(0.1, 5, (n, 3))], -1)
    num = np.concatenate([np.zeros((n, 2)), rng.uniform(0.1, 50, (n, 2))], -1)
    margins(num[:10], den[:10])  # compile the small shape: the big call compiles its own
    t0 = time.perf_counter()
    m = margins(num, den)
    m.gain_margin.block_until_ready()
    elapsed = time.perf_counter() - t0
    assert m.gain_margin.shape == (n,) and elapsed < 30
    idx = rng.integers(0, n, 5)
    worst, _ = _check(num[idx], den[idx])
    assert worst < 1e-6


# ---- derivatives (issue 9 item 3): custom_jvp, implicit differentiation at the crossovers

_SMOOTH_FIELDS = ("gain_margin", "phase_margin_deg", "delay_margin_s", "phase_crossover_freq",
                  "gain_crossover_freq", "delay_margin_freq")  # fmt: skip


def _along(nums, dens, vn, vd, field):
    import jax.numpy as jnp

    def f(t):
        return getattr(margins(nums + t[:, None] * vn, dens + t[:, None] * vd), field)

    return f, jnp.zeros(nums.shape[0])


def test_margin_derivatives_against_central_differences():
    """Forward (jvp) and reverse (vjp) derivatives of every margin and crossover frequency along
    random coefficient directions, against central differences, on the random systems above.
    Points where the margin is not differentiable (a switch of the selected crossover, a
    crossover appearing or vanishing within the step) are recognised by two difference steps
    disagreeing and left out; at least half of the finite entries must remain."""
    import jax

    nums, dens, _ = _random_systems(400, seed=11)
    rng = np.random.default_rng(5)
    vn = rng.normal(size=nums.shape) * (nums != 0) * np.abs(nums)
    vd = rng.normal(size=dens.shape) * (dens != 0) * np.abs(dens)
    h = 1e-6
    checked = 0
    for field in _SMOOTH_FIELDS:
        f, t0 = _along(nums, dens, vn, vd, field)
        y0 = np.asarray(f(t0))
        _, fwd = jax.jvp(f, (t0,), (np.ones_like(t0),))
        _, pull = jax.vjp(f, t0)
        (rev,) = pull(np.ones_like(y0))
        fwd, rev = np.asarray(fwd), np.asarray(rev)
        with np.errstate(invalid="ignore"):  # inf - inf where there is no crossover
            fd1 = (np.asarray(f(t0 + h)) - np.asarray(f(t0 - h))) / (2 * h)
            fd2 = (np.asarray(f(t0 + h / 2)) - np.asarray(f(t0 - h / 2))) / h
        assert np.all(np.isfinite(fwd)) and np.all(np.isfinite(rev)), field
        np.testing.assert_allclose(rev, fwd, rtol=1e-10, atol=0)  # transposed, rounding
        finite = np.isfinite(y0)
        assert np.all(fwd[~finite] == 0), field  # no crossover / infinite margin: 0
        smooth = finite & np.isfinite(fd1) & (np.abs(fd1 - fd2) <= 1e-6 * (np.abs(fd1) + 1e-9))
        assert smooth.sum() >= 0.5 * finite.sum() and smooth.sum() > 20, (field, smooth.sum())
        err = np.abs(fwd[smooth] - fd1[smooth]) / np.maximum(np.abs(fd1[smooth]), 1e-8)
        assert np.max(err) <= 1e-5, (field, np.max(err))
        checked += int(smooth.sum())
        print(field, int(smooth.sum()), int(finite.sum()), float(np.max(err)))
    assert checked > 500


def test_delay_margin_gradient_of_the_learning_rate_is_finite_in_reverse_mode():
    """The issue's case: reverse mode through margins gave NaN; now both modes give the
    derivative that central differences give."""
    import jax

    def dm(g):
        return margins(*loop_direct(12.0, 36.0, g, 0.0, 1.0, 1.0)).delay_margin_s

    fd = (dm(100.0 + 1e-4) - dm(100.0 - 1e-4)) / 2e-4
    for d in (jax.grad(dm)(100.0), jax.jacfwd(dm)(100.0)):
        assert np.isfinite(d)
        assert float(d) == pytest.approx(float(fd), rel=1e-6)
    assert float(fd) == pytest.approx(-0.4103, abs=1e-4)  # the value the issue measured


def test_pe_inputs_accept_jax_arrays_and_keep_numpy_values():
    import jax
    import jax.numpy as jnp

    from hafc_jax.analysis.excitation import learning_inputs, pe_levels

    a0, a1 = np.array([[0.2, 0.2, 0.2]]), np.array([[1.5, 1.5, 1.5]])
    g = np.array([[0.1, 0.3, 0.2]])
    for mode in ("norm", "axis_max", "per_axis"):
        ref = pe_levels(a0, a1, g, gamma_mode=mode)
        got = pe_levels(jnp.asarray(a0), jnp.asarray(a1), jnp.asarray(g), gamma_mode=mode)
        assert all(isinstance(v, np.ndarray) for v in ref.values())
        for k in ref:
            np.testing.assert_array_equal(np.asarray(got[k]), ref[k])
    for law in ("direct", "indirect", "hybrid_rls"):
        p = {"gamma": np.array([10.0, 20.0]), "mu": np.array([0.1, 0.2]),
             "lam": np.array([1.0, 2.0]), "r": np.array([3.0, 4.0])}  # fmt: skip
        ref = learning_inputs(p, law)
        got = learning_inputs({k: jnp.asarray(v) for k, v in p.items()}, law)
        for k in ref:
            np.testing.assert_array_equal(np.asarray(got[k]), ref[k])

    # and the predicted plant-input delay margin differentiates back to the PE level
    def dm(alpha0):
        pe = pe_levels(alpha0 * jnp.ones((1, 3)), jnp.ones((1, 3)), 0.1 * jnp.ones((1, 3)))
        num, den = loop_plant_input(12.0, 36.0, 1e3 * pe["alpha0"], 0.0)
        return margins(num, den).delay_margin_s[0, 1]

    fd = (dm(0.2 + 1e-7) - dm(0.2 - 1e-7)) / 2e-7
    assert float(jax.grad(dm)(0.2)) == pytest.approx(float(fd), rel=1e-6)


# ---- issue 10 item 4: the eigensolver-free fast path, its fallback, and the batch buckets


def _margin_arrays(m):
    return {f: np.asarray(getattr(m, f), float) for f in m._fields}


def test_fast_path_matches_companion_eigenvalues_where_it_does_not_flag():
    """The fast path (bracketed Newton, closed forms, Routh) against the companion-eigenvalue
    method on random systems of degree <= 3 and the paper's loops: equal where it does not flag
    a system (to 1e-9), and it flags few, so the comparison covers most systems. (Against
    python-control: the tests above, whose degree-3 loops take the fast path.)"""
    nums, dens, _ = _random_systems(256, seed=2007, D=3)
    gam = np.logspace(-1, 4, 21)
    loops = [loop_direct(2.0, 2.0, gam, 0.0, 1.0, 1.0), loop_direct(1.0, 0.5, gam, 10.0, 1.0, 1.0),
             loop_plant_input(2.0, 2.0, gam, 0.1 * gam)]  # fmt: skip
    paper = [np.concatenate([np.asarray(nd[k]) for nd in loops]) for k in (0, 1)]
    sets = [(nums, dens), tuple(paper)]  # degree 3 (the fast path's; 6 goes to eigenvalues)
    for num, den in sets:
        fast, eig = margins(num, den, method="fast"), margins(num, den, method="eig")
        flagged = margins_flagged(num, den)
        assert flagged.mean() < 0.05, flagged.mean()
        for field, a in _margin_arrays(fast).items():
            b = _margin_arrays(eig)[field]
            np.testing.assert_allclose(a[~flagged], b[~flagged], rtol=1e-9, atol=0, err_msg=field)


def test_random_degree3_systems_match_python_control_on_the_fast_path():
    """Degree <= 3 (the paper's loops' degree) takes the eigensolver-free path by default."""
    nums, dens, stable = _random_systems(256, seed=2010, D=3)
    assert margins_flagged(nums, dens).mean() < 0.05  # most systems take the fast path
    worst, ours_stable = _check(nums, dens)
    np.testing.assert_array_equal(ours_stable, stable)
    assert worst < 1e-6


def test_tangency_and_marginal_closed_loop_go_to_the_eigensolver():
    """L = 2s/(s+1)^2 touches |L| = 1 at w = 1 without crossing (|num|^2 - |den|^2 = -(w^2-1)^2):
    whether that double root is 'exactly real' is rounding (python-control finds it at
    w = 1 + 1e-8 with PM = +180, the eigenvalues here at w = 1 with PM = -180), so the fast path
    hands the system to the eigensolver, and margins() returns exactly the eigenvalue method's
    values (the method before issue 10). So does
    s^3 + s (closed-loop roots on the imaginary axis) and a gain crossover at w ~ 1e-8."""
    num = np.array([[0.0, 0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1e-8, 1.0]])
    den = np.array([[0.0, 1.0, 2.0, 1.0], [1.0, 0.0, 1.0, -1.0], [0.0, 1e8, 1e8, 0.0]])
    assert margins_flagged(num, den).all()
    auto, eig = _margin_arrays(margins(num, den)), _margin_arrays(margins(num, den, "eig"))
    for field in auto:
        np.testing.assert_array_equal(auto[field], eig[field], err_msg=field)
    assert not auto["closed_loop_stable"][1]  # roots 0, +-j: not in the open left half-plane


def test_no_recompilation_per_batch_size():
    """Batch sizes that share a power-of-two bucket add no trace of the compiled function, and
    the padded rows do not leak into the results."""
    from hafc_jax.analysis.margins import TRACE_COUNTS, bucket_size

    assert [bucket_size(n) for n in (1, 64, 65, 128, 129, 5000)] == [64, 64, 128, 128, 256, 8192]
    nums, dens, _ = _random_systems(128, seed=3, D=3)
    whole = _margin_arrays(margins(nums, dens))
    before = TRACE_COUNTS["fast"]
    for n in (65, 100, 127):
        part = _margin_arrays(margins(nums[:n], dens[:n]))
        for field, a in part.items():
            assert a.shape[0] == n
            np.testing.assert_array_equal(a, whole[field][:n], err_msg=field)
    assert TRACE_COUNTS["fast"] == before  # the bucket of 128 was compiled once, above
