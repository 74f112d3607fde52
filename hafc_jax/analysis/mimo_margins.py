"""Margins of a square MIMO loop ``L(jw)`` given by its frequency response (issue 20).

``response(rows, w)`` evaluates ``L`` (negative feedback, closed by ``I + L``) of the batch rows
``rows`` (n,) at frequencies ``w`` (n, k) -> (n, k, m, m). Every margin is found on a log grid
and its frequency refined on ``response`` itself (so the grid sets only which crossings are
seen, not their accuracy).

- **Loop at a time** at channel ``i`` (the others closed): ``L_i = 1/S_ii - 1`` with
  ``S = (I + L)^-1``. Gain, phase and delay margins in python-control's ``stability_margins``
  conventions (as ``margins.py``): GM ``1/|L_i|`` at the phase crossover (``Im L_i = 0``,
  ``Re L_i < 0``) with the smallest ``|log GM|``; PM ``mod(angle L_i, 360) - 180`` at the gain
  crossover (``|L_i| = 1``) with the smallest ``|PM|``; DM ``min_k mod(PM_k, 360) (pi/180) /
  w_k`` over the gain crossovers (MATLAB ``allmargin``).
- **Disk margins** (Seiler, Packard, Gahinet, IEEE CSM 2020; python-control ``disk_margins``),
  skew ``sigma``: ``alpha(w) = 1/mu(S + (sigma - 1)/2 I)``; loop at a time ``mu`` is the modulus
  of the ``i``-th diagonal entry; simultaneous (all channels perturbed at once, independent
  complex scalars) ``mu`` is the structured singular value with a diagonal complex block
  structure, computed as its D-scaled upper bound ``inf_D sigma_max(D M D^-1)``, which equals
  ``mu`` for at most three blocks (Doyle 1982). The infimum over ``log D`` is convex; it is
  minimised by the ellipsoid method with the subgradient ``sigma (|u_i|^2 - |v_i|^2)`` (``u``,
  ``v`` the top singular vectors) to a relative gap of ``MU_RTOL``. The disk gain margin (dB)
  and phase margin (deg) follow from alpha as in python-control.
- **Common delay** on every channel at once: ``det(I + e^{-jw tau} L) = 0`` where an eigen-locus
  ``lambda_k(jw)`` of ``L`` crosses the unit circle; ``tau = mod(arg lambda_k - pi, 2 pi) / w``,
  the smallest over crossings (exact for one delay on all channels).

Margins are margins only where the closed loop is stable: ``closed_loop_stable`` is from its
eigenvalues, which the caller has (``aircraft_loop.closed_loop_matrix``).
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

W_GRID = np.logspace(-4, 3, 2451)  # rad/s: 350 points a decade
W_DC = 1e-7  # rad/s: where L(0) is read (its real part is even in w: error O(w^2))
MU_RTOL = 1e-10
X_MAX = 40.0  # |log d| bound of the D scaling: where the infimum is at infinity (a triangular
# structure, e.g. a surface without effect) the bound is within ~exp(-40) of it
_REFINE_STEPS = 60
L_ZERO = 1e-9  # a phase crossover where |L_i| is below this is rounding (GM > 1e9: none)


class LoopMargins(NamedTuple):
    """Loop-at-a-time classical margins, per channel (..., m)."""

    gain_margin: np.ndarray
    phase_crossover_freq: np.ndarray
    phase_margin_deg: np.ndarray
    gain_crossover_freq: np.ndarray
    delay_margin_s: np.ndarray
    delay_margin_freq: np.ndarray


class DiskMargins(NamedTuple):
    """Disk margins: ``margin`` (the disk size alpha), gain (dB) and phase (deg) margins, and
    the frequency (a margin's name holds "margin": larger is better, as the sweep reductions
    read it)."""

    margin: np.ndarray
    gain_margin_db: np.ndarray
    phase_margin_deg: np.ndarray
    freq: np.ndarray


def sensitivity(L):
    m = L.shape[-1]
    return np.linalg.inv(np.eye(m) + L)


def channel_loops(L):
    """``L_i = 1/S_ii - 1`` (..., m): channel i's loop with the other channels closed."""
    S = sensitivity(L)
    return 1.0 / np.diagonal(S, axis1=-2, axis2=-1) - 1.0


# --- crossings ---------------------------------------------------------------------------


def _brackets(f, valid):
    """Indices (row, i) where ``f`` changes sign between grid points i and i+1 (both valid)."""
    s = np.sign(f)
    cross = (s[:, :-1] * s[:, 1:] < 0) | ((s[:, :-1] == 0) & valid[:, :-1])
    cross &= valid[:, :-1] & valid[:, 1:]
    return np.nonzero(cross)


def _refine(fun, rows, lo, hi, f_lo, f_hi):
    """The root of ``fun(rows, t, brackets) = 0`` (``t = log w``; ``brackets`` the indices of the
    brackets evaluated) in each bracket ``[lo, hi]``, by the
    Illinois method (regula falsi, the end kept twice in a row has its value halved: superlinear
    convergence); brackets stop once they are 1e-15 wide or hit the root exactly."""
    lo, hi, f_lo, f_hi = (np.array(x, np.float64) for x in (lo, hi, f_lo, f_hi))
    kept = np.zeros(lo.shape, np.int8)  # +1: lo kept last time, -1: hi kept
    live = np.arange(lo.size)
    for _ in range(_REFINE_STEPS):
        live = live[(hi[live] - lo[live] > 1e-15 * np.maximum(1.0, np.abs(hi[live])))
                    & (f_lo[live] != 0) & (f_hi[live] != 0)]  # fmt: skip
        if live.size == 0:
            break
        a, b, fa, fb = lo[live], hi[live], f_lo[live], f_hi[live]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a * fb - b * fa) / (fb - fa)
        t = np.where(np.isfinite(t) & (t > a) & (t < b), t, 0.5 * (a + b))
        ft = fun(rows[live], t, live)
        same = np.sign(ft) == np.sign(fa)  # the root is in [t, b]: lo moves, hi is kept
        k = kept[live]
        halve_hi = same & (k == -1)
        halve_lo = ~same & (k == 1)
        lo[live] = np.where(same, t, a)
        f_lo[live] = np.where(same, ft, np.where(halve_lo, 0.5 * fa, fa))
        hi[live] = np.where(same, b, t)
        f_hi[live] = np.where(same, np.where(halve_hi, 0.5 * fb, fb), ft)
        kept[live] = np.where(same, -1, 1)
    exact_lo = f_lo == 0
    exact_hi = f_hi == 0
    return np.where(exact_lo, lo, np.where(exact_hi, hi, 0.5 * (lo + hi)))


def _channel(response, i):
    def at(rows, t):
        w = np.exp(t)[:, None]
        return channel_loops(response(rows, w))[:, 0, i]

    return at


def _log_modulus(at):
    return lambda rows, t, _: np.log(np.abs(at(rows, t)))


def _imag(at):
    return lambda rows, t, _: at(rows, t).imag


def loop_at_a_time(response, n_rows: int, m: int, w=W_GRID, L=None) -> LoopMargins:
    """Classical margins of each channel's loop (module docstring), (n_rows, m) each; ``L``:
    the response on the grid ``w`` where the caller has it."""
    rows_all = np.arange(n_rows)
    if L is None:
        L = response(rows_all, np.broadcast_to(w, (n_rows, w.size)))
    Lg = channel_loops(L)
    lw = np.log(w)
    out = {k: np.full((n_rows, m), np.nan) for k in LoopMargins._fields}
    for i in range(m):
        li = Lg[..., i]
        finite = np.isfinite(li)
        at = _channel(response, i)
        # gain crossovers: log|L_i| = 0
        with np.errstate(divide="ignore"):  # |L_i| = 0: a channel without gain, no crossing
            g = np.log(np.abs(li))
        r, j = _brackets(g, finite & (g > -np.inf))
        wgc = np.exp(_refine(_log_modulus(at), r, lw[j], lw[j + 1], g[r, j], g[r, j + 1]))
        Lc = at(r, np.log(wgc))
        pm = np.mod(np.degrees(np.angle(Lc)), 360.0) - 180.0
        dm = np.mod(pm, 360.0) * np.pi / 180.0 / wgc
        # phase crossovers: Im L_i = 0 with Re L_i < 0
        im = li.imag
        rp, jp = _brackets(im, finite)
        neg = (li.real[rp, jp] < 0) | (li.real[rp, jp + 1] < 0)  # others cannot be a crossover
        rp, jp = rp[neg], jp[neg]
        wpc = np.exp(_refine(_imag(at), rp, lw[jp], lw[jp + 1], im[rp, jp], im[rp, jp + 1]))
        Lp = at(rp, np.log(wpc))
        keep = (Lp.real < 0) & (np.abs(Lp) > L_ZERO)  # |L| <= L_ZERO: a channel without gain
        rp, wpc, gm = rp[keep], wpc[keep], 1.0 / np.abs(Lp[keep])
        # w = 0 is a phase crossover where L_i(0) is finite and negative (python-control)
        l0 = at(rows_all, np.full(n_rows, np.log(W_DC)))
        dc = (np.abs(l0) < 1e8) & (l0.real < -L_ZERO) & (np.abs(l0.imag) <= 1e-3 * np.abs(l0.real))
        rp = np.concatenate([rows_all[dc], rp])
        wpc = np.concatenate([np.zeros(int(dc.sum())), wpc])
        gm = np.concatenate([1.0 / np.abs(l0.real[dc]), gm])
        _select(out, "phase_margin_deg", "gain_crossover_freq", r, i, np.abs(pm), pm, wgc, np.inf)
        _select(out, "delay_margin_s", "delay_margin_freq", r, i, dm, dm, wgc, np.inf)
        rank = np.maximum(gm, 1.0 / gm)
        _select(out, "gain_margin", "phase_crossover_freq", rp, i, rank, gm, wpc, np.inf)
    return LoopMargins(**out)


def _select(out, name, fname, rows, i, rank, value, freq, missing):
    """Per row, the candidate with the smallest ``rank`` (ties: lowest frequency)."""
    out[name][:, i] = missing
    order = np.lexsort((freq, rank))  # by rank, then frequency
    seen = set()
    for k in order:
        row = rows[k]
        if row in seen:
            continue
        seen.add(row)
        out[name][row, i] = value[k]
        out[fname][row, i] = freq[k]


# --- disk margins ------------------------------------------------------------------------


def _top_singular(N):
    u, s, vh = np.linalg.svd(N)
    return s[..., 0], u[..., :, 0], np.conj(vh[..., 0, :])


def _scaled(M, x):
    d = np.exp(np.concatenate([x, np.zeros((*x.shape[:-1], 1))], -1))
    return M * d[..., :, None] / d[..., None, :]


def mu_upper(M, rtol=MU_RTOL, max_iter=2000):
    """``inf_D sigma_max(D M D^-1)`` over positive diagonal D (M (..., m, m) complex), by the
    ellipsoid method in ``log D`` (the last entry fixed at 1, the others within ``X_MAX``)."""
    M = np.asarray(M, complex)
    shape, m = M.shape[:-2], M.shape[-1]
    M = M.reshape(-1, m, m)
    if m == 1:
        return np.abs(M[:, 0, 0]).reshape(shape)
    n = m - 1
    x = _osborne(M)
    P = np.broadcast_to(np.eye(n) * (2 * X_MAX) ** 2, (M.shape[0], n, n)).copy()
    best = np.full(M.shape[0], np.inf)
    active = np.ones(M.shape[0], bool)
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        xi = x[idx]
        out = np.abs(xi) > X_MAX  # outside the box: a feasibility cut, no evaluation
        outside = out.any(-1)
        s, u, v = _top_singular(_scaled(M[idx], np.clip(xi, -X_MAX, X_MAX)))
        best[idx] = np.where(outside, best[idx], np.minimum(best[idx], s))
        g = (s[:, None] * (np.abs(u) ** 2 - np.abs(v) ** 2))[:, :n]
        g = np.where(outside[:, None], np.sign(xi) * out, g)
        Pi = P[idx]
        Pg = np.einsum("kij,kj->ki", Pi, g)
        gPg = np.einsum("ki,ki->k", g, Pg)
        gap = np.sqrt(np.maximum(gPg, 0.0))
        # converged; or the ellipsoid collapsed to rounding (then its centre is the answer)
        done = (~outside & (gap <= rtol * best[idx])) | ~(gPg > 1e-300)
        active[idx[done]] = False
        keep = ~done
        idx, Pg, gPg, Pi = idx[keep], Pg[keep], gPg[keep], Pi[keep]
        if idx.size == 0:
            break
        gt = Pg / np.sqrt(gPg)[:, None]
        x[idx] = x[idx] - gt / (n + 1)
        fac = n * n / (n * n - 1.0) if n > 1 else 1.0
        if n == 1:  # the 1-D ellipsoid is bisection: halve the interval
            P[idx] = Pi / 4.0
            continue
        P[idx] = fac * (Pi - 2.0 / (n + 1) * gt[:, :, None] * gt[:, None, :])
    return best.reshape(shape)


def _osborne(M, sweeps=6):
    """A starting scaling: Osborne's balancing of ``|M|`` (log D, last entry 0)."""
    A = np.abs(M) + 1e-300
    m = A.shape[-1]
    x = np.zeros((A.shape[0], m))
    for _ in range(sweeps):
        for i in range(m):
            d = np.exp(x)
            row = np.sum(A[:, i, :] * d[:, i, None] / d, -1) - A[:, i, i]
            col = np.sum(A[:, :, i] * d / d[:, i, None], -1) - A[:, i, i]
            ok = (row > 1e-250) & (col > 1e-250)
            step = np.where(ok, 0.5 * (np.log(col + 1e-300) - np.log(row + 1e-300)), 0.0)
            x[:, i] = np.clip(x[:, i] + step, -X_MAX / 2, X_MAX / 2)
    x = x - x[:, -1:]
    return np.clip(x[:, :-1], -X_MAX, X_MAX)


def disk_from_alpha(alpha, skew=0.0):
    """python-control's disk gain (dB) and phase (deg) margins of a disk size ``alpha``."""
    alpha = np.asarray(alpha, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        gmin = (1 - 0.5 * alpha * (1 - skew)) / (1 + 0.5 * alpha * (1 + skew))
        gmax = (1 + 0.5 * alpha * (1 - skew)) / (1 - 0.5 * alpha * (1 + skew))
        dgm = 20 * np.log10(np.minimum(1 / gmin, gmax))
        dgm = np.where(np.isnan(dgm), np.inf, dgm)
        c = (1 + gmin * gmax) / (gmin + gmax)
        dpm = np.where(np.abs(c) >= 1.0, np.inf, np.degrees(np.arccos(np.clip(c, -1, 1))))
        dpm = np.where(np.isinf(gmax), 90.0, dpm)
    return dgm, dpm


def disk_margins(L, w, skew=0.0, simultaneous=True) -> tuple[DiskMargins, DiskMargins | None]:
    """Disk margins of ``L`` (..., nw, m, m) on the grid ``w`` (nw,): loop at a time (per
    channel, (..., m)) and, with ``simultaneous``, all channels at once ((...,)). The margin is
    the smallest over the grid (python-control's convention); refine the grid to refine it."""
    m = L.shape[-1]
    M = sensitivity(L) + 0.5 * (skew - 1.0) * np.eye(m)
    diag = np.abs(np.diagonal(M, axis1=-2, axis2=-1))  # (..., nw, m)
    k = np.argmax(diag, axis=-2)
    peak = np.take_along_axis(diag, k[..., None, :], -2)[..., 0, :]
    a = 1.0 / peak
    one = DiskMargins(a, *disk_from_alpha(a, skew), np.asarray(w)[k])
    if not simultaneous:
        return one, None
    mu = _peak_mu(M)
    ks = np.argmax(mu, axis=-1)
    a = 1.0 / np.take_along_axis(mu, ks[..., None], -1)[..., 0]
    return one, DiskMargins(a, *disk_from_alpha(a, skew), np.asarray(w)[ks])


def _peak_mu(M):
    """``mu`` at every grid point where it can be the peak: the cheap bound ``sigma_max`` of the
    Osborne-scaled M bounds it from above and ``max |M_ii|`` from below, so only points whose
    cheap bound reaches the best converged value need the ellipsoid (others get their bound)."""
    shape, m = M.shape[:-2], M.shape[-1]
    flat = M.reshape(-1, M.shape[-3], m, m)
    nb, nw = flat.shape[:2]
    x0 = _osborne(flat.reshape(-1, m, m))
    cheap = np.linalg.svd(_scaled(flat.reshape(-1, m, m), x0), compute_uv=False)[:, 0]
    cheap = cheap.reshape(nb, nw)
    lower = np.max(np.abs(np.diagonal(flat, axis1=-2, axis2=-1)), -1)
    mu = cheap.copy()
    exact = np.zeros((nb, nw), bool)
    best = np.max(lower, -1)
    while True:
        need = (~exact) & (cheap >= best[:, None] * (1 - 1e-12))
        if not need.any():
            break
        # the top few candidates of each row at a time
        order = np.argsort(-np.where(need, cheap, -np.inf), axis=-1)[:, :8]
        pick = np.zeros_like(need)
        np.put_along_axis(pick, order, True, -1)
        pick &= need
        r, j = np.nonzero(pick)
        mu[r, j] = mu_upper(flat[r, j])
        exact[r, j] = True
        best = np.maximum(best, np.max(np.where(exact, mu, -np.inf), -1))
    return mu.reshape(shape)


# --- common delay ------------------------------------------------------------------------


def _track(lam):
    """Eigen-loci continuous along the grid: each point's eigenvalues permuted to the nearest
    previous ones (m! permutations; m = 3 here)."""
    m = lam.shape[-1]
    perms = np.array(list(itertools.permutations(range(m))))
    out = lam.copy()
    for i in range(1, lam.shape[-2]):
        cand = out[:, i][:, perms]  # (n, P, m)
        cost = np.sum(np.abs(cand - out[:, i - 1][:, None, :]), -1)
        out[:, i] = cand[np.arange(out.shape[0]), np.argmin(cost, -1)]
    return out


def common_delay_margin(response, n_rows: int, w=W_GRID, L=None):
    """``(delay_margin_s, freq)`` (n_rows,) of one delay on every channel (module docstring);
    ``L``: the response on the grid ``w`` where the caller has it."""
    rows_all = np.arange(n_rows)
    if L is None:
        L = response(rows_all, np.broadcast_to(w, (n_rows, w.size)))
    lam = _track(np.linalg.eigvals(L))
    lw = np.log(w)
    best = np.full(n_rows, np.inf)
    freq = np.full(n_rows, np.nan)
    for k in range(lam.shape[-1]):
        with np.errstate(divide="ignore"):
            g = np.log(np.abs(lam[..., k]))
        r, j = _brackets(g, np.isfinite(g))
        t = _refine(_locus(response, lam[r, j, k]), r, lw[j], lw[j + 1], g[r, j], g[r, j + 1])
        wc = np.exp(t)
        ev = np.linalg.eigvals(response(r, wc[:, None]))[:, 0]
        lc = ev[np.arange(r.size), np.argmin(np.abs(np.abs(ev) - 1.0), -1)]
        tau = np.mod(np.angle(lc) - np.pi, 2 * np.pi) / wc
        for row, tk, wk in zip(r, tau, wc, strict=True):
            if tk < best[row] or (tk == best[row] and wk < freq[row]):
                best[row], freq[row] = tk, wk
    return best, freq


def _locus(response, start):
    """``log|lambda(jw)|`` of the eigen-locus that starts at ``start`` (one per bracket, its
    left end's eigenvalue): at each evaluation the eigenvalue nearest the last one taken."""
    last = start.copy()

    def f(rows, t, brackets):
        ev = np.linalg.eigvals(response(rows, np.exp(t)[:, None]))[:, 0]
        pick = ev[np.arange(rows.size), np.argmin(np.abs(ev - last[brackets, None]), -1)]
        last[brackets] = pick
        return np.log(np.abs(pick))

    return f
