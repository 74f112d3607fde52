"""Batched classical stability margins of SISO loops ``L(s) = num(s)/den(s)``.

Conventions are those of python-control's ``stability_margins`` (unit negative
feedback), checked against it in ``tests/test_analysis_margins.py``:

- Crossovers are roots of real polynomials in ``x = w^2``: gain crossovers
  ``|num(jw)|^2 - |den(jw)|^2 = 0`` with ``w > 0``; phase crossovers
  ``Im(num(jw) conj(den(jw))) = 0`` with ``w >= 0`` (``w = 0`` included, as python-control
  does) where ``L(jw)`` lies on the closed negative real axis and is finite. python-control
  takes the roots from companion eigenvalues and counts one as real only if its imaginary part
  is exactly zero (``numpy.isreal``), so tangencies that do not cross are usually dropped.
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

How the roots are found (issue 10), ``method`` of ``margins``:

- ``"fast"`` (the default path for loops of degree <= ``FAST_MAX_DEGREE`` = 4; the paper's loops
  have degree 3): no eigensolver. ``_real_roots.nonnegative_roots`` isolates the real roots by
  the derivative cascade (each root of ``F``'s derivative splits the axis into intervals where
  ``F`` is monotone), starts each interval from the closed-form root of the quadratic or cubic
  (trigonometric/Cardano) and polishes it by safeguarded Newton in the bracket; higher degrees
  iterate from the bracket alone. Exact zero roots are divided out (as LAPACK's balancing
  isolates them). Closed-loop stability is Routh-Hurwitz on ``den + num``. Every operation is
  elementwise over the batch (coefficients as columns), so XLA fuses it into a few vectorised
  loops with no per-system LAPACK call.
- A system is *flagged* where the fast path could disagree with the eigenvalues about which
  roots are exactly real: a near-multiple root or a tangency (``|F(c)| <= 1e-9 sum|F_k| c^k`` at a
  critical point ``c``), a root within ``1e-13 B`` of ``x = 0`` (``B`` Fujiwara's root bound),
  an iteration not converged to ``64 eps`` of the evaluation, or a closed-loop root within
  ``1e-9 B`` of the imaginary axis (Routh of ``den + num`` at ``s -/+ 1e-9 B`` disagree).
- ``"eig"``: companion eigenvalues for every system (the method before issue 10, LAPACK
  ``geev``, CPU only). ``"auto"`` (default): ``"fast"``, with the flagged systems recomputed by
  ``"eig"`` (on the host: gathered, padded to their own bucket, scattered back; inside a trace:
  a ``lax.cond``); ``"eig"`` for loops of degree above ``FAST_MAX_DEGREE``.
- Concrete batches are padded to a power of two (at least ``MIN_BUCKET``; ``bucket_size``), so
  a new batch size compiles nothing new (``TRACE_COUNTS``). The GM selection ranks ``|log GM|``
  by the equivalent ``max(GM, 1/GM)`` (logarithms are slow on XLA:CPU).

Measured in ``benchmarks/margins_speed.py`` (docs/benchmarks.md has the table).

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

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..cache.programs import disk_jit
from ._poly import pad_to, poly_val
from ._precision import check_precision
from ._real_roots import horner, nonnegative_roots, root_bound, sort_ascending
from .roots import companion_roots_jnp, cpu_device

# Which root finder: "fast" (closed form / bracketed Newton, _real_roots.py, no LAPACK),
# "eig" (companion eigenvalues, the general method), "auto" (fast, and eig for the systems
# the fast path flags, inside one trace: what margins_traced uses).
METHODS = ("fast", "eig", "auto")
# Batches are padded to a power of two at least this large (one compilation per bucket).
MIN_BUCKET = 64
# "auto" uses the fast path up to this loop degree (the paper's loops have degree 3), companion
# eigenvalues above it: the fast path's compile time grows quickly with the degree (about 3x
# eig's at degree 6) while the eigensolver's cost per system is small there anyway.
FAST_MAX_DEGREE = 4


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


# ---- polynomials as columns (lists of batch-shaped arrays, highest power first)


def _cols(p):
    return [p[..., k] for k in range(p.shape[-1])]


def _mul(a, b):
    out = [None] * (len(a) + len(b) - 1)
    for i, ai in enumerate(a):
        for j, bj in enumerate(b):
            out[i + j] = ai * bj if out[i + j] is None else out[i + j] + ai * bj
    return out


def _reflect(p):  # p(-s)
    n = len(p) - 1
    return [c if (n - i) % 2 == 0 else -c for i, c in enumerate(p)]


def _magnitude_cols(nc, dc):
    """``|num(jw)|^2 - |den(jw)|^2`` in ``x = w^2`` (``D + 1`` columns)."""
    e = [a - b for a, b in zip(_mul(nc, _reflect(nc)), _mul(dc, _reflect(dc)), strict=True)]
    d = len(nc) - 1
    # s^(2j) = (-1)^j x^j; even powers sit at indices 0, 2, ..., 2D
    return [e[2 * i] if (d - i) % 2 == 0 else -e[2 * i] for i in range(d + 1)]


def _phase_cols(nc, dc):
    """``q(x)`` with ``Im(num(jw) conj(den(jw))) = w q(w^2)`` (``D`` columns)."""
    f = _mul(nc, _reflect(dc))
    d = len(nc) - 1
    # s^(2j+1) = j (-1)^j w^(2j+1); odd powers sit at indices 1, 3, ..., 2D - 1
    return [f[2 * i + 1] if (d - 1 - i) % 2 == 0 else -f[2 * i + 1] for i in range(d)]


def _eval(nc, dc, w):
    """``num(jw)``, ``den(jw)`` (complex; 0 where ``w`` is nan)."""
    s = jnp.where(jnp.isnan(w), 0.0, 1j * w)
    return horner(nc, s), horner(dc, s)


# ---- crossover frequencies and closed-loop stability, by either method


def _sqrt_or_nan(xs):
    return [jnp.sqrt(x) for x in xs]  # nan stays nan


def _crossings_fast(nc, dc):
    """Gain crossovers (ascending, ``D``), phase crossovers ``w > 0`` and exact zeros
    (``D - 1``), closed-loop stability, and where an eigensolver might disagree."""
    xc, amb_c = nonnegative_roots(_magnitude_cols(nc, dc), strict=True)
    q = _phase_cols(nc, dc)
    xp, amb_p = nonnegative_roots(q, strict=False) if len(q) >= 2 else ([], False)
    stable, amb_s = _hurwitz(nc, dc)
    return _sqrt_or_nan(xc), _sqrt_or_nan(xp), stable, amb_c | amb_p | amb_s


def _crossings_eig(nc, dc):
    def real_sqrt(r, strict):
        xr = jnp.real(r)
        ok = jnp.isfinite(xr) & (jnp.imag(r) == 0) & ((xr > 0) if strict else (xr >= 0))
        return _cols(jnp.sort(jnp.where(ok, jnp.sqrt(jnp.where(ok, xr, 1.0)), jnp.nan), -1))

    wc = real_sqrt(companion_roots_jnp(jnp.stack(_magnitude_cols(nc, dc), -1)), True)
    q = _phase_cols(nc, dc)
    wp = real_sqrt(companion_roots_jnp(jnp.stack(q, -1)), False) if len(q) >= 2 else []
    cl_p = [a + b for a, b in zip(nc, dc, strict=True)]
    cl = companion_roots_jnp(jnp.stack(cl_p, -1))
    nonzero = jnp.any(jnp.stack(cl_p, -1) != 0, -1)
    stable = jnp.all(jnp.isnan(cl) | (jnp.real(cl) < 0), axis=-1) & nonzero
    return wc, wp, stable


def _taylor_shift(p, a):
    """Coefficients of ``p(s + a)`` (repeated synthetic division)."""
    p = list(p)
    n = len(p) - 1
    for i in range(n):
        for j in range(1, n - i + 1):
            p[j] = p[j] + a * p[j - 1]
    return p


def _routh_stable(p):
    """Routh-Hurwitz: all roots in ``Re s < 0``; and whether the array hit an exact zero (or
    a non-finite entry) in its first column, where the test is undecided."""
    n = len(p) - 1
    lead_i, _ = _leading_index(p)
    # shift the leading nonzero coefficient first (trailing zeros: the same first column)
    sh = []
    for k in range(n + 1):
        v = jnp.zeros_like(p[0])
        for i in range(n + 1):
            src = i + k
            if src <= n:
                v = jnp.where(lead_i == i, p[src], v)
        sh.append(v)
    deg = n - lead_i
    rows = [sh[0::2], sh[1::2]]
    width = len(rows[0])
    rows[1] = rows[1] + [jnp.zeros_like(p[0])] * (width - len(rows[1]))
    for _ in range(n - 1):
        a, b = rows[-2], rows[-1]
        piv = jnp.where(b[0] == 0, 1.0, b[0])
        nxt = [(b[0] * a[k + 1] - a[0] * b[k + 1]) / piv for k in range(width - 1)]
        rows.append(nxt + [jnp.zeros_like(p[0])])
    first = [r[0] for r in rows]
    ok = jnp.ones(jnp.shape(p[0]), bool)
    undecided = jnp.zeros(jnp.shape(p[0]), bool)
    sign0 = first[0] > 0
    for i, f in enumerate(first):
        inside = i <= deg
        ok = ok & (~inside | ((f > 0) == sign0) & (f != 0))
        undecided = undecided | (inside & ((f == 0) | ~jnp.isfinite(f)))
    return ok & (lead_i <= n), undecided


def _leading_index(p):
    n = len(p)
    idx = jnp.full(jnp.shape(p[0]), n)
    for i in range(n - 1, -1, -1):
        idx = jnp.where(p[i] != 0, i, idx)
    return idx, None


def _hurwitz(nc, dc):
    """Closed loop ``den + num`` stable (Routh), and undecided where a root lies within
    ``1e-9`` of the largest root magnitude from the imaginary axis (the eigenvalues' real
    parts could then have either sign) or the Routh array hits a zero."""
    p = [a + b for a, b in zip(nc, dc, strict=True)]
    delta = 1e-9 * root_bound(p)
    left, u1 = _routh_stable(_taylor_shift(p, -delta))  # roots of p(s - d): roots + d
    right, u2 = _routh_stable(_taylor_shift(p, delta))  # roots - d
    # left: all Re < -d; right: all Re < d. They differ iff some root has |Re| <= d.
    return left, (left != right) | u1 | u2


# ---- the margins from the crossover frequencies


def _pick(cols, idx):
    out = cols[0]
    for i, c in enumerate(cols[1:], 1):
        out = jnp.where(idx == i, c, out)
    return out


def _first_argmin(vals):
    best, idx = vals[0], jnp.zeros(jnp.shape(vals[0]), jnp.int32)
    for i, v in enumerate(vals[1:], 1):
        better = v < best
        best = jnp.where(better, v, best)
        idx = jnp.where(better, i, idx)
    return idx


def _margins_values(num, den, wc, wx):
    """The margins' floats from the crossover frequencies (``wc (..., D)`` ascending,
    ``wx (..., D - 1)`` the phase-polynomial roots), and the selections (for the tangents)."""
    nc, dc = _cols(num), _cols(den)
    wc = _cols(wc)
    # ---- gain crossovers: |L(jw)| = 1
    pm_all, dm_all = [], []
    for w in wc:
        n_c, d_c = _eval(nc, dc, w)
        pm = jnp.remainder(jnp.degrees(jnp.angle(n_c / d_c)), 360.0) - 180.0
        pm = jnp.where(jnp.isnan(w), jnp.nan, pm)
        pm_all.append(pm)
        dm_all.append(jnp.radians(jnp.remainder(pm, 360.0)) / w)
    has_c = ~jnp.isnan(wc[0])  # ascending, nan last
    i_pm = _first_argmin([jnp.where(jnp.isnan(p), jnp.inf, jnp.abs(p)) for p in pm_all])
    i_dm = _first_argmin([jnp.where(jnp.isnan(d), jnp.inf, d) for d in dm_all])
    pm = jnp.where(has_c, _pick(pm_all, i_pm), jnp.inf)
    wgc = jnp.where(has_c, _pick(wc, i_pm), jnp.nan)
    dm = jnp.where(has_c, _pick(dm_all, i_dm), jnp.inf)
    wdm = jnp.where(has_c, _pick(wc, i_dm), jnp.nan)

    # ---- phase crossovers: L(jw) real, on the closed negative real axis, finite
    q_nonzero = jnp.zeros(has_c.shape, bool)
    for c in _phase_cols(nc, dc):
        q_nonzero = q_nonzero | (c != 0)
    w0 = jnp.where(q_nonzero, 0.0, jnp.nan)  # w = 0 is always a root of w q(w^2)
    wp, mags = [], []
    for w in [w0, *_cols(wx)]:
        n_p, d_p = _eval(nc, dc, w)
        finite = (d_p != 0) & ~jnp.isnan(w)
        l_p = n_p / jnp.where(finite, d_p, 1.0)
        # python-control keeps ``L <= 0`` in numpy's lexicographic complex order
        neg = (jnp.real(l_p) < 0) | ((jnp.real(l_p) == 0) & (jnp.imag(l_p) <= 0))
        wp.append(jnp.where(finite & neg, w, jnp.nan))
        mags.append(jnp.abs(l_p))
    wp, mags = sort_ascending(wp, mags)
    gm_all = [jnp.where(jnp.isnan(w), jnp.nan, 1.0 / m) for w, m in zip(wp, mags, strict=True)]
    valid = [~jnp.isnan(w) for w in wp]
    all_inf = jnp.ones(has_c.shape, bool)
    for v, g in zip(valid, gm_all, strict=True):
        all_inf = all_inf & (~v | jnp.isinf(g))
    # |log GM| ranks as max(GM, 1/GM) (monotone in it; no logarithm: they are slow on XLA:CPU)
    with np.errstate(divide="ignore"):
        score = [
            jnp.where(v, jnp.maximum(g, 1.0 / g), jnp.inf)
            for v, g in zip(valid, gm_all, strict=True)
        ]
    # the first valid entry with the smallest score; entries with infinite score tie like
    # numpy's np.where(== min)
    best = score[0]
    for sc in score[1:]:
        best = jnp.minimum(best, sc)
    hit = [v & (sc == best) for v, sc in zip(valid, score, strict=True)]
    i_gm = jnp.zeros(has_c.shape, jnp.int32)
    for i in range(len(hit) - 1, -1, -1):
        i_gm = jnp.where(hit[i], i, i_gm)
    gm = jnp.where(all_inf, jnp.inf, _pick(gm_all, i_gm))
    wpc = jnp.where(all_inf, jnp.nan, _pick(wp, i_gm))

    st = functools.partial(jnp.stack, axis=-1)
    picks = (i_pm, i_dm, i_gm, has_c, all_inf)
    floats = (gm, pm, dm, wpc, wgc, wdm, st(wc), st(pm_all), st(dm_all), st(wp), st(gm_all))
    return floats, picks


def _tangents(num, den, dnum, dden, wc, wp, picks):
    """Tangents of the margins' floats from those of the coefficients (implicit function)."""
    i_pm, i_dm, i_gm, has_c, all_inf = picks

    def lval(n, d_, w):
        nv, dv = _eval_arrays(n, d_, w)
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


def _eval_arrays(num, den, w):
    s = 1j * w
    s0 = jnp.where(jnp.isnan(w), 0.0, s)
    return poly_val(num, s0), poly_val(den, s0)


@jax.custom_jvp
def _margin_floats(num, den, wc, wx):
    return _margins_values(num, den, wc, wx)[0]


@_margin_floats.defjvp
def _margin_floats_jvp(primals, tangents):
    num, den, wc, wx = primals  # the crossovers' own tangents are not used: implicit function
    dnum, dden = tangents[:2]
    out, picks = _margins_values(num, den, wc, wx)
    return out, _tangents(num, den, dnum, dden, out[6], out[9], picks)


def _crossings(num, den, method):
    """``(wc (..., D), wx (..., D - 1), stable, flagged)`` by ``method`` (see ``METHODS``)."""
    nc, dc = _cols(num), _cols(den)
    st = functools.partial(jnp.stack, axis=-1)

    def stack(wc, wx):
        wx = st(wx) if wx else jnp.zeros(num.shape[:-1] + (0,))
        return st(wc), wx

    if method == "auto" and num.shape[-1] - 1 > FAST_MAX_DEGREE:
        method = "eig"
    if method == "eig":
        wc, wx, stable = _crossings_eig(nc, dc)
        return *stack(wc, wx), stable, jnp.zeros(stable.shape, bool)
    wc, wx, stable, flagged = _crossings_fast(nc, dc)
    wc, wx = stack(wc, wx)
    flagged = jnp.broadcast_to(flagged, stable.shape)
    if method == "fast":
        return wc, wx, stable, flagged

    def merged():
        e_wc, e_wx, e_stable = _crossings(num, den, "eig")[:3]
        f = flagged[..., None]
        return jnp.where(f, e_wc, wc), jnp.where(f, e_wx, wx), jnp.where(flagged, e_stable, stable)

    wc, wx, stable = jax.lax.cond(jnp.any(flagged), merged, lambda: (wc, wx, stable))
    return wc, wx, stable, flagged


def _margins_core(num, den, method="auto"):
    """``(Margins, flagged)``: ``flagged`` marks the systems the fast path could not settle
    (recomputed with eigenvalues when ``method == "auto"``; see the module docstring)."""
    c = _crossings(jax.lax.stop_gradient(num), jax.lax.stop_gradient(den), method)
    wc, wx, stable, flagged = jax.tree_util.tree_map(jax.lax.stop_gradient, c)
    gm, pm, dm, wpc, wgc, wdm, wc, pm_all, dm_all, wp, gm_all = _margin_floats(num, den, wc, wx)
    m = Margins(gm, pm, dm, wpc, wgc, wdm, stable, wc, pm_all, dm_all, wp, gm_all)
    return m, flagged


def margins_traced(num, den):
    """The pure function (jit/vmap/grad inside a larger trace): fast path, eigenvalues for the
    flagged systems (a ``lax.cond``: under ``vmap`` both run). Same-length ``num``, ``den``."""
    return _margins_core(num, den, "auto")[0]


# ---- the host entry point: bucketed batches, the flagged systems recomputed separately

# traces of the compiled functions below in this process (a program loaded from the disk cache,
# ``cache.programs``, is compiled without a trace: it counts in ``programs.STATS["loaded"]``)
TRACE_COUNTS = {"fast": 0, "eig": 0, "auto": 0}


def reset_trace_counts() -> None:
    """Zero ``TRACE_COUNTS`` (a diagnostic: how many times each compiled margin function has
    been traced in this process; three integers, so bounded by construction)."""
    for k in TRACE_COUNTS:
        TRACE_COUNTS[k] = 0


@disk_jit("analysis.margins", static_argnums=(2,))  # a warm process neither traces nor lowers
def _compiled(num, den, method):
    TRACE_COUNTS[method] += 1  # runs at trace time only
    return _margins_core(num, den, method)


def bucket_size(n):
    """The padded batch size for ``n`` systems: a power of two, at least ``MIN_BUCKET``."""
    return max(MIN_BUCKET, 1 << max(n - 1, 0).bit_length())


def _padded(num, den, size):
    k = size - num.shape[0]
    if k == 0:
        return num, den
    # padding rows: L = 0 / 1 (no crossover, nothing flagged)
    pad_num = np.zeros((k, num.shape[1]))
    pad_den = np.zeros((k, den.shape[1]))
    pad_den[:, -1] = 1.0
    return np.concatenate([num, pad_num]), np.concatenate([den, pad_den])


def _run(num, den, method):
    cpu = cpu_device()
    with jax.default_device(cpu):
        return _compiled(jax.device_put(num, cpu), jax.device_put(den, cpu), method)


def margins(num, den, method="auto"):
    """Stability margins of ``L = num/den`` (see module docstring for conventions).

    ``num (..., n)``, ``den (..., m)``: real coefficients, highest power first, batch on
    the leading axes, zero-padded leading coefficients allowed. Returns ``Margins`` of
    arrays on the CPU device. A batch of 10^5 loops runs in one call.

    ``method``: ``"auto"`` (default) the eigensolver-free fast path, with the systems it flags
    recomputed by companion eigenvalues; ``"eig"`` eigenvalues for every system; ``"fast"``
    the fast path alone (flagged systems keep its values: for testing). Concrete inputs are
    padded to a power-of-two batch (``bucket_size``), so a new batch size compiles nothing
    new; inside a trace (``jax.grad`` of a function calling ``margins``) the call is
    ``margins_traced`` on the given shape.

    Runs in float64 only: raises ``PrecisionError`` (a ``ValueError``) when JAX's x64 is off
    (``hafc_jax.enable_x64()`` switches it on) unless ``HAFC_JAX_X64=0`` asks for float32.
    """
    check_precision("margins")
    if method not in METHODS:
        raise ValueError(f"margins: method {method!r} is not one of {METHODS}")
    if isinstance(num, jax.core.Tracer) or isinstance(den, jax.core.Tracer):
        num, den = _aligned(jnp.asarray(num, jnp.float64), jnp.asarray(den, jnp.float64))
        cpu = cpu_device()
        with jax.default_device(cpu):
            return _traced_cpu(jax.device_put(num, cpu), jax.device_put(den, cpu))
    num, den = _aligned(np.asarray(num, np.float64), np.asarray(den, np.float64))
    batch, n = num.shape[:-1], num.shape[-1]
    num, den = num.reshape(-1, n), den.reshape(-1, n)
    size = num.shape[0]
    if method == "auto" and n - 1 > FAST_MAX_DEGREE:
        method = "eig"
    m, flagged = _run(*_padded(num, den, bucket_size(size)), "eig" if method == "eig" else "fast")
    idx = np.flatnonzero(np.asarray(flagged)[:size]) if method == "auto" else np.zeros(0, int)
    if idx.size:  # recompute the flagged systems by eigenvalues, scatter them back (jitted)
        sub_size = bucket_size(idx.size)
        sub, _ = _run(*_padded(num[idx], den[idx], sub_size), "eig")
        where = np.full(sub_size, m.gain_margin.shape[0])  # padding rows: out of range, dropped
        where[: idx.size] = idx
        with jax.default_device(cpu_device()):
            m = _scatter(m, sub, jax.device_put(where, cpu_device()))
    if size == m.gain_margin.shape[0] and batch == (size,):
        return m  # a full bucket: no copy
    cpu = cpu_device()
    return Margins(*(jax.device_put(np.asarray(a)[:size].reshape(batch + a.shape[1:]), cpu)
                     for a in m))  # fmt: skip


@jax.jit
def _scatter(m, sub, where):
    return Margins(*(a.at[where].set(b, mode="drop") for a, b in zip(m, sub, strict=True)))


def margins_flagged(num, den):
    """Which systems the fast path hands to the eigensolver (bool, the batch shape). Float64
    only, as ``margins``."""
    check_precision("margins_flagged")
    num, den = _aligned(np.asarray(num, np.float64), np.asarray(den, np.float64))
    batch, n = num.shape[:-1], num.shape[-1]
    num, den = num.reshape(-1, n), den.reshape(-1, n)
    _, flagged = _run(*_padded(num, den, bucket_size(num.shape[0])), "fast")
    return np.asarray(flagged)[: num.shape[0]].reshape(batch)


def _aligned(num, den):
    """Both padded to the same length (at least 2) and broadcast to one batch shape."""
    n = max(num.shape[-1], den.shape[-1], 2)
    if isinstance(num, np.ndarray) and isinstance(den, np.ndarray):
        num, den = (np.concatenate([np.zeros(p.shape[:-1] + (n - p.shape[-1],)), p], -1)
                    for p in (num, den))  # fmt: skip
        return np.broadcast_arrays(num, den)
    return jnp.broadcast_arrays(pad_to(num, n), pad_to(den, n))


@jax.jit
def _traced_cpu(num, den):
    return margins_traced(num, den)
