"""Batched classical stability margins of SISO loops ``L(s) = num(s)/den(s)``.

Conventions are those of python-control's ``stability_margins`` (unit negative
feedback), checked against it in ``tests/test_analysis_margins.py``:

- Crossovers are found exactly, as roots of real polynomials in ``x = w^2`` (companion
  eigenvalues): gain crossovers ``|num(jw)|^2 - |den(jw)|^2 = 0`` with ``w > 0``; phase
  crossovers ``Im(num(jw) conj(den(jw))) = 0`` with ``w >= 0`` (``w = 0`` included, as
  python-control does) where ``L(jw)`` lies on the closed negative real axis and is finite.
  A root counts as real only if its imaginary part is exactly zero (``numpy.isreal``,
  as python-control), so tangencies that do not cross are usually dropped.
- ``gain_margin`` (absolute, not dB): ``1/|L(j w_pc)|`` at the phase crossover whose
  ``|log GM|`` is smallest; ``inf`` (frequency nan) if there is none or all are ``inf``.
- ``phase_margin_deg``: ``mod(angle L(j w_gc), 360) - 180`` in ``[-180, 180)`` at the gain
  crossover with the smallest ``|PM|``; ``inf`` (frequency nan) if ``|L|`` never crosses 1.
- ``delay_margin_s`` (not in python-control; MATLAB ``allmargin`` convention): at every
  gain crossover ``DM_i = mod(PM_i, 360) (pi/180) / w_i``, the smallest pure delay that
  puts the Nyquist curve through -1 there (a negative PM counts as ``PM + 360``, as
  allmargin reports); ``delay_margin_s = min_i DM_i`` (not the DM at the smallest PM),
  with its frequency; ``inf``/nan without a gain crossover. It is a margin only if the
  closed loop is stable: see ``closed_loop_stable``.
- Ties are broken towards the lowest frequency.

Everything runs in one jitted call on the CPU device (the eigensolver is CPU-only).

Derivatives (issue 9): the margins are differentiable in the coefficients, in forward and
reverse mode, by implicit differentiation at each crossover (a ``custom_jvp``; the values are
those of the plain computation). At a gain crossover ``F(w) = |num(jw)|^2 - |den(jw)|^2 = 0``
moves by ``dw = -(dF/dnum dnum + dF/dden dden) / (dF/dw)``; the phase there, the phase margin
and ``DM = PM (pi/180) / w`` follow by the chain rule. A phase crossover moves the same way along
``Im(num(jw) conj(den(jw))) = 0`` (the one at ``w = 0`` stays), and ``GM = 1/|L(jw)|``. Which
crossover sets a margin does not change under a small perturbation, so the derivative is that of
the selected one; a missing crossover (nan) or an infinite margin has derivative 0; a tangency
(``dF/dw = 0``) has none (0 is returned).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._poly import magnitude_polynomial, pad_to, phase_polynomial, poly_val
from .roots import companion_roots_jnp, on_cpu


class Margins(NamedTuple):
    """Margins of a batch of loops; scalars have the batch shape, ``*_all`` add ``(D,)``."""

    gain_margin: jnp.ndarray  # absolute; inf where no phase crossover
    phase_margin_deg: jnp.ndarray  # inf where no gain crossover
    delay_margin_s: jnp.ndarray  # inf where no gain crossover
    phase_crossover_freq: jnp.ndarray  # rad/s, sets gain_margin; nan if none
    gain_crossover_freq: jnp.ndarray  # rad/s, sets phase_margin_deg; nan if none
    delay_margin_freq: jnp.ndarray  # rad/s, the gain crossover setting delay_margin_s
    closed_loop_stable: jnp.ndarray  # bool: all roots of den + num in Re s < 0
    gain_crossover_freqs_all: jnp.ndarray  # (..., D) ascending, nan-padded
    phase_margins_deg_all: jnp.ndarray  # (..., D) at those frequencies
    delay_margins_s_all: jnp.ndarray  # (..., D)
    phase_crossover_freqs_all: jnp.ndarray  # (..., D) ascending (0 first), nan-padded
    gain_margins_all: jnp.ndarray  # (..., D)


def _real_nonneg_sqrt(x_roots, strict):
    """``sqrt(x)`` for exactly real roots ``x > 0`` (``>= 0`` if not strict), else nan."""
    xr = jnp.real(x_roots)
    real = jnp.isfinite(xr) & (jnp.imag(x_roots) == 0)
    ok = real & ((xr > 0) if strict else (xr >= 0))
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, xr, 1.0)), jnp.nan)


def _eval(num, den, w):
    s = 1j * w
    s0 = jnp.where(jnp.isnan(w), 0.0, s)
    return poly_val(num, s0), poly_val(den, s0)


def _margins_values(num, den):
    d = num.shape[-1] - 1
    # ---- gain crossovers: |L(jw)| = 1
    wc = _real_nonneg_sqrt(companion_roots_jnp(magnitude_polynomial(num, den)), strict=True)
    wc = jnp.sort(wc, axis=-1)  # nan last
    n_c, d_c = _eval(num, den, wc)
    l_c = n_c / d_c
    pm_all = jnp.remainder(jnp.degrees(jnp.angle(l_c)), 360.0) - 180.0
    pm_all = jnp.where(jnp.isnan(wc), jnp.nan, pm_all)
    dm_all = jnp.radians(jnp.remainder(pm_all, 360.0)) / wc
    has_c = jnp.any(~jnp.isnan(wc), axis=-1)
    i_pm = jnp.argmin(jnp.where(jnp.isnan(pm_all), jnp.inf, jnp.abs(pm_all)), axis=-1)
    i_dm = jnp.argmin(jnp.where(jnp.isnan(dm_all), jnp.inf, dm_all), axis=-1)

    def pick(a, i):
        return jnp.take_along_axis(a, i[..., None], axis=-1)[..., 0]

    pm = jnp.where(has_c, pick(pm_all, i_pm), jnp.inf)
    wgc = jnp.where(has_c, pick(wc, i_pm), jnp.nan)
    dm = jnp.where(has_c, pick(dm_all, i_dm), jnp.inf)
    wdm = jnp.where(has_c, pick(wc, i_dm), jnp.nan)

    # ---- phase crossovers: L(jw) real, on the closed negative real axis, finite
    q = phase_polynomial(num, den)  # (..., D)
    q_nonzero = jnp.any(q != 0, axis=-1)
    if d >= 2:
        wx = _real_nonneg_sqrt(companion_roots_jnp(q), strict=False)
    else:
        wx = jnp.zeros(q.shape[:-1] + (0,))
    w0 = jnp.where(q_nonzero, 0.0, jnp.nan)[..., None]  # w = 0 is always a root of w q(w^2)
    wp = jnp.concatenate([w0, wx], axis=-1)  # (..., D)
    n_p, d_p = _eval(num, den, wp)
    finite = (d_p != 0) & ~jnp.isnan(wp)
    l_p = n_p / jnp.where(finite, d_p, 1.0)
    # python-control keeps ``L <= 0`` in numpy's lexicographic complex order
    neg = (jnp.real(l_p) < 0) | ((jnp.real(l_p) == 0) & (jnp.imag(l_p) <= 0))
    keep = finite & neg
    wp = jnp.where(keep, wp, jnp.nan)
    order = jnp.argsort(wp, axis=-1)
    wp = jnp.take_along_axis(wp, order, axis=-1)
    mag = jnp.take_along_axis(jnp.abs(l_p), order, axis=-1)
    gm_all = jnp.where(jnp.isnan(wp), jnp.nan, 1.0 / mag)
    valid = ~jnp.isnan(wp)
    all_inf = jnp.all(~valid | jnp.isinf(gm_all), axis=-1)
    with np.errstate(divide="ignore"):
        score = jnp.where(valid, jnp.abs(jnp.log(gm_all)), jnp.nan)
    # argmin over valid entries; entries with infinite score tie like numpy's np.where(==min)
    score = jnp.where(valid, score, jnp.inf)
    best = jnp.min(score, axis=-1, keepdims=True)
    i_gm = jnp.argmax(valid & (score == best), axis=-1)
    gm = jnp.where(all_inf, jnp.inf, pick(gm_all, i_gm))
    wpc = jnp.where(all_inf, jnp.nan, pick(wp, i_gm))

    picks = (i_pm, i_dm, i_gm, has_c, all_inf)
    return (gm, pm, dm, wpc, wgc, wdm, wc, pm_all, dm_all, wp, gm_all), picks


def _tangents(num, den, dnum, dden, wc, wp, picks):
    """Tangents of the margins' floats from those of the coefficients (implicit function)."""
    i_pm, i_dm, i_gm, has_c, all_inf = picks

    def lval(n, d_, w):
        nv, dv = _eval(n, d_, w)
        return nv, dv

    def mag(n, d_, w):
        nv, dv = lval(n, d_, w)
        return jnp.abs(nv) ** 2 - jnp.abs(dv) ** 2

    def cross(n, d_, w):
        nv, dv = lval(n, d_, w)
        return jnp.imag(nv * jnp.conj(dv))

    def ratio(n, d_, w):
        nv, dv = lval(n, d_, w)
        return nv / jnp.where(dv == 0, 1.0, dv)

    def moved(f, w, valid):
        ws = jnp.where(valid, w, 1.0)
        _, f_p = jax.jvp(lambda n, d_: f(n, d_, ws), (num, den), (dnum, dden))
        _, f_w = jax.jvp(lambda x: f(num, den, x), (ws,), (jnp.ones_like(ws),))
        ok = valid & (f_w != 0)
        return ws, jnp.where(ok, -f_p / jnp.where(ok, f_w, 1.0), 0.0)

    def rel_change(w, dw, valid):  # dL / L at a crossover that moves by dw
        ws = jnp.where(valid, w, 1.0)
        lv, dl = jax.jvp(ratio, (num, den, ws), (dnum, dden, dw))
        return jnp.where(valid & (lv != 0), dl / jnp.where(lv != 0, lv, 1.0), 0.0)

    vc = ~jnp.isnan(wc)
    wcs, dwc = moved(mag, wc, vc)
    rc = rel_change(wc, dwc, vc)
    dpm_all = jnp.where(vc, jnp.degrees(jnp.imag(rc)), 0.0)
    pm_all = jnp.remainder(jnp.degrees(jnp.angle(ratio(num, den, wcs))), 360.0) - 180.0
    dm_all = jnp.radians(jnp.remainder(pm_all, 360.0)) / wcs
    ddm_all = jnp.where(vc, jnp.radians(dpm_all) / wcs - dm_all / wcs * dwc, 0.0)
    vp = ~jnp.isnan(wp) & (wp > 0)
    _, dwp = moved(cross, wp, vp)
    rp = rel_change(wp, dwp, ~jnp.isnan(wp))
    mag_p = jnp.abs(ratio(num, den, jnp.where(jnp.isnan(wp), 1.0, wp)))
    fin = ~jnp.isnan(wp) & (mag_p > 0)
    dgm_all = jnp.where(fin, -jnp.real(rp) / jnp.where(fin, mag_p, 1.0), 0.0)

    def pick(a, i):
        return jnp.take_along_axis(a, i[..., None], axis=-1)[..., 0]

    zero = jnp.zeros(has_c.shape)
    dgm = jnp.where(all_inf, zero, pick(dgm_all, i_gm))
    dwpc = jnp.where(all_inf, zero, pick(dwp, i_gm))
    dpm = jnp.where(has_c, pick(dpm_all, i_pm), zero)
    dwgc = jnp.where(has_c, pick(dwc, i_pm), zero)
    ddm = jnp.where(has_c, pick(ddm_all, i_dm), zero)
    dwdm = jnp.where(has_c, pick(dwc, i_dm), zero)
    return (dgm, dpm, ddm, dwpc, dwgc, dwdm, dwc, dpm_all, ddm_all, dwp, dgm_all)


@jax.custom_jvp
def _margin_floats(num, den):
    return _margins_values(num, den)[0]


@_margin_floats.defjvp
def _margin_floats_jvp(primals, tangents):
    num, den = primals
    dnum, dden = tangents
    out, picks = _margins_values(num, den)
    wc, wp = out[6], out[9]
    return out, _tangents(num, den, dnum, dden, wc, wp, picks)


def _margins_core(num, den):
    gm, pm, dm, wpc, wgc, wdm, wc, pm_all, dm_all, wp, gm_all = _margin_floats(num, den)
    # ---- closed loop (unit negative feedback): roots of den + num
    cl = companion_roots_jnp(jax.lax.stop_gradient(den + num))
    stable = jnp.all(jnp.isnan(cl) | (jnp.real(cl) < 0), axis=-1) & jnp.any(den + num != 0, -1)
    return Margins(gm, pm, dm, wpc, wgc, wdm, stable, wc, pm_all, dm_all, wp, gm_all)


margins_traced = _margins_core  # the pure function (jit/vmap/grad inside a larger trace)


_margins_cpu = on_cpu(_margins_core)


def margins(num, den):
    """Stability margins of ``L = num/den`` (see module docstring for conventions).

    ``num (..., n)``, ``den (..., m)``: real coefficients, highest power first, batch on
    the leading axes, zero-padded leading coefficients allowed. Returns ``Margins`` of
    arrays on the CPU device. A batch of 10^5 loops runs in one call.
    """
    num = jnp.asarray(num, dtype=jnp.float64)
    den = jnp.asarray(den, dtype=jnp.float64)
    n = max(num.shape[-1], den.shape[-1], 2)
    num, den = pad_to(num, n), pad_to(den, n)
    num, den = jnp.broadcast_arrays(num, den)
    return _margins_cpu(num, den)
