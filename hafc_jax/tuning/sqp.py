"""``method = "sqp"``: a first-order SQP step with a trust region, on box-normalised coordinates.

The margin constraint is active at the constrained optimum (the unconstrained ISE optimum sits
at the oscillation edge, docs/tuning.md section 7), so instead of approaching it through a
penalty (the augmented Lagrangian of ``tuner.py``, which in 20 steps crossed the constraint
without settling on it) each step is projected onto the linearised constraints:

- at the accepted iterate ``u`` (box coordinates in [0, 1]^n) with ``f = ln J``, its gradient
  ``df``, the normalised constraints ``g`` (feasible ``g <= 0``) and their Jacobian ``A``, the
  model is ``f + df d + d^T H d / 2`` with ``H`` a BFGS estimate of the Lagrangian's Hessian
  (Powell-damped; the first model ``(|df|/delta) I``, rescaled by the first secant pair,
  Nocedal & Wright (6.20)); the working set is every constraint whose linearisation the free
  model step would violate (``g_j + backoff + A_j d > 0``), less near-copies of a more violated
  one (``independent``: the same margin at several scenarios);
- the step is ``d = r + t``: the minimum-norm restoration ``r = -A^+ (g + backoff)`` onto the
  working set's linearised boundary (``backoff``: a small target inside it, so the
  linearisation error lands on the feasible side) and the model's Newton step ``t`` in the null
  space of ``A``, cut to the trust radius ``delta`` (the restoration first); a constraint of
  the working set that is satisfied and whose multiplier (from ``df + H d + A^T nu = 0``) is
  negative does not block the descent and is dropped;
- a box bound at which the descent points outward fixes that coordinate (an equality row);
  the step is clipped to the box;
- the trial is accepted when it lowers the merit ``phi = f + mu sum_j max(0, g_j)`` (an exact
  penalty: ``mu`` is raised to twice the largest multiplier seen), and not when its run left
  its bounds (status != 0); on acceptance the trust radius grows (x2, up to ``trust_max``) if
  the step used it, on rejection it shrinks to half the step's length and the start stays;
  the secant pair updates ``H`` either way;
- a start is converged when it is feasible and its model (curvature from >= 1 secant pair)
  predicts a decrease below ``tol``
  in ln J (or its radius fell below ``trust_min``); the tuner stops when every start is, or by
  the patience rule (``tuner.tune``).

One batched gradient call per iteration evaluates every start's trial (as for the optax path).
"""

from __future__ import annotations

import numpy as np

EPS = 1e-12


def _null_space(a, n):
    """An orthonormal basis (n, n - rank) of the null space of ``a (m, n)``."""
    if a.shape[0] == 0:
        return np.eye(n)
    _, sv, vt = np.linalg.svd(a)
    rank = int(np.sum(sv > 1e-12 * max(sv.max(initial=0.0), 1.0)))
    return vt[rank:].T


def qp_step(df, g, dg, u, delta, backoff, hess=None):
    """One start's step ``d (n,)``, multipliers ``nu (c,)`` and the model's predicted decrease.

    ``df (n,)``, ``g (c,)`` (non-finite: no such constraint), ``dg (c, n)``, all in box
    coordinates; ``u (n,)`` the point in [0, 1]^n; ``delta`` the trust radius; ``hess (n, n)``
    the quasi-Newton Hessian of the Lagrangian (None: ``(|df|/delta) I``, so that a free step
    has the length of the radius). The step is ``d = r + t``: the minimum-norm restoration
    ``r`` onto the working set's linearised constraints (aimed at ``-backoff``) and the
    Newton step ``t`` of the model in their null space, both cut to the trust radius."""
    n, c = df.shape[0], g.shape[0]
    dg = np.nan_to_num(dg)
    if hess is None:
        hess = np.eye(n) * max(np.linalg.norm(df), EPS) / delta
    gt = np.where(np.isfinite(g), g + backoff, -np.inf)
    # a box bound at which the descent points outward holds (an equality row)
    fixed = [i for i in range(n)
             if (u[i] <= EPS and df[i] > 0) or (u[i] >= 1.0 - EPS and df[i] < 0)]  # fmt: skip
    d_free = _newton(df, hess, np.eye(n)[fixed], np.zeros(len(fixed)), delta)
    work = [j for j in range(c)
            if np.linalg.norm(dg[j]) > EPS and gt[j] + dg[j] @ d_free > 0]  # fmt: skip
    work = independent(dg, work, gt + dg @ d_free)
    nu = np.zeros(c)
    while True:
        a = np.vstack([dg[work], np.eye(n)[fixed]])
        rhs = np.r_[gt[work], np.zeros(len(fixed))]
        d = _newton(df, hess, a, rhs, delta)
        if not work:
            break
        nu_w = -np.linalg.lstsq(a.T, df + hess @ d, rcond=None)[0][: len(work)]
        drop = [k for k, j in enumerate(work) if nu_w[k] < 0 and gt[j] <= 0]
        if not drop:
            nu[work] = np.maximum(nu_w, 0.0)
            break
        work.pop(min(drop, key=lambda k: nu_w[k]))
    d = _clip(u, d)
    pred = -(df @ d + 0.5 * d @ hess @ d)
    return d, nu, pred


# a working-set row whose part outside the span of the rows kept before it is below this
# fraction of its length is a near-copy of them (the same margin at two scenarios)
DEPENDENT = 0.1


def independent(dg, work: list[int], viol) -> list[int]:
    """The working set without near-copies: rows taken in order of their violation ``viol``
    (at the free step), the most violated first, each kept only where its part outside the
    span of those kept has at least ``DEPENDENT`` of its length. A constraint at several
    scenarios gives near-parallel rows with different values; the minimum-norm restoration
    onto all of them solves for their small differences (a long step in the wrong direction,
    cut to the trust radius: on the GTM's twelve-scenario problem the pitch rate's restoration
    stalled for 37 iterations while the roll rate moved). With one row, or rows apart, the
    working set is unchanged."""
    if len(work) < 2:
        return work
    kept, basis = [], np.zeros((0, dg.shape[1]))
    for j in sorted(work, key=lambda j: -viol[j]):
        row = dg[j] / np.linalg.norm(dg[j])
        rest = row - basis.T @ (basis @ row)
        if np.linalg.norm(rest) >= DEPENDENT:
            kept.append(j)
            basis = np.vstack([basis, rest / np.linalg.norm(rest)])
    return sorted(kept)


def _newton(df, hess, a, rhs, delta):
    """``r + t``: ``r = -a^+ rhs`` (minimum norm, to ``a d + rhs = 0``), ``t`` the model's
    Newton step in the null space of ``a``; cut to ``|d| <= delta``."""
    n = df.shape[0]
    r = -np.linalg.lstsq(a, rhs, rcond=None)[0] if a.shape[0] else np.zeros(n)
    rn = np.linalg.norm(r)
    if rn >= delta:
        return r * (delta / rn)
    z = _null_space(a, n)
    if z.shape[1] == 0:
        return r
    rh = z.T @ hess @ z
    try:
        w = np.linalg.solve(rh, -z.T @ (df + hess @ r))
    except np.linalg.LinAlgError:
        w = -z.T @ (df + hess @ r)
    t = z @ w
    if np.linalg.norm(r + t) <= delta:
        return r + t
    # the largest s in [0, 1] with |r + s t| = delta
    tt, rt = t @ t, r @ t
    s = (-rt + np.sqrt(max(rt**2 + tt * (delta**2 - rn**2), 0.0))) / max(tt, EPS)
    return r + s * t


def _clip(u, d):
    return np.clip(u + d, 0.0, 1.0) - u


def bfgs(hess, s, y):
    """Powell-damped BFGS update of ``hess`` with the step ``s`` and the change ``y`` of the
    Lagrangian's gradient (stays positive definite)."""
    hs = hess @ s
    shs = s @ hs
    if shs <= EPS:
        return hess
    sy = s @ y
    if sy < 0.2 * shs:
        theta = 0.8 * shs / (shs - sy)
        y = theta * y + (1.0 - theta) * hs
        sy = s @ y
    return hess - np.outer(hs, hs) / shs + np.outer(y, y) / sy


def merit(f, g, mu):
    """``f + mu sum max(0, g)`` per start (non-finite g: no crossover, satisfied)."""
    viol = np.where(np.isfinite(g), np.maximum(g, 0.0), 0.0)
    return f + mu * np.sum(viol, axis=-1)


class TrustState:
    """Per start: the accepted point and its evaluation, the trust radius, the penalty weight
    of the merit, the quasi-Newton Hessian of the Lagrangian."""

    def __init__(self, n_starts: int, delta0: float, mu0: float):
        self.valid = np.zeros(n_starts, bool)
        self.delta = np.full(n_starts, float(delta0))
        self.mu = np.full(n_starts, float(mu0))
        self.u = self.f = self.g = self.df = self.dg = None
        self.hess = [None] * n_starts
        self.scaled = np.zeros(n_starts, bool)  # the first secant pair rescales the identity
        self.nu = None
        self.step_len = np.zeros(n_starts)
        self.pred = np.full(n_starts, np.inf)

    def _grad_l(self, df, dg, k):
        return df + (np.nan_to_num(dg).T @ self.nu[k] if self.nu is not None else 0.0)

    def update(self, u, f, g, df, dg, ok, trust_max):
        """Accept or reject each start's trial; returns the accepted mask."""
        if self.u is None:
            self.u, self.f, self.g, self.df, self.dg = u.copy(), f.copy(), g.copy(), df, dg
            accept = ok.copy()
        else:
            for k in np.flatnonzero(ok & self.valid):  # the secant pair, accepted or not
                if self.hess[k] is not None:
                    s = u[k] - self.u[k]
                    y = self._grad_l(df[k], dg[k], k) - self._grad_l(self.df[k], self.dg[k], k)
                    if not self.scaled[k] and s @ y > EPS:  # Nocedal & Wright (6.20)
                        self.hess[k] = np.eye(len(s)) * (y @ y) / (s @ y)
                        self.scaled[k] = True
                    self.hess[k] = bfgs(self.hess[k], s, y)
            better = merit(f, g, self.mu) < merit(self.f, self.g, self.mu)
            accept = ok & (better | ~self.valid)
            grow = accept & (self.step_len >= 0.9 * self.delta)
            self.delta = np.where(grow, np.minimum(2.0 * self.delta, trust_max), self.delta)
            shrink = ~accept & self.valid
            self.delta = np.where(shrink, 0.5 * np.maximum(self.step_len, 1e-12), self.delta)
            sel = accept[:, None]
            self.u = np.where(sel, u, self.u)
            self.f = np.where(accept, f, self.f)
            self.g = np.where(sel, g, self.g)
            self.df = np.where(sel, df, self.df)
            self.dg = np.where(accept[:, None, None], dg, self.dg)
        self.valid |= accept
        return accept

    def steps(self, backoff):
        """The next trial of every start (box coordinates) and the multipliers."""
        n_s = self.u.shape[0]
        d = np.zeros_like(self.u)
        nu = np.zeros(self.g.shape)
        for k in range(n_s):
            if not self.valid[k]:
                continue
            if self.hess[k] is None:  # the first model: a free step as long as the radius
                n = self.u.shape[1]
                self.hess[k] = np.eye(n) * max(np.linalg.norm(self.df[k]), EPS) / self.delta[k]
            d[k], nu[k], self.pred[k] = qp_step(self.df[k], self.g[k], self.dg[k], self.u[k],
                                                self.delta[k], backoff, self.hess[k])  # fmt: skip
        self.nu = nu
        self.mu = np.maximum(self.mu, 2.0 * nu.max(axis=-1, initial=0.0))
        self.step_len = np.linalg.norm(d, axis=-1)
        return self.u + d, nu

    def rescale(self, col: int, ratio: float, delta0: float):
        """A minimum constraint's limit ``L`` became ``L / ratio``: ``g = 1 - q/L`` and its
        Jacobian follow (``g' = 1 - ratio (1 - g)``, ``dg' = ratio dg``); the trust radius is
        reset to at least ``delta0`` (the new boundary is a restoration step away)."""
        self.g = self.g.copy()
        self.dg = self.dg.copy()
        self.g[:, col] = 1.0 - ratio * (1.0 - self.g[:, col])
        self.dg[:, col] *= ratio
        self.delta = np.maximum(self.delta, delta0)

    def converged(self, tol, trust_min):
        """Per start: feasible where accepted, and the model (its curvature from at least one
        secant pair) predicts less than ``tol`` (in ln J: a relative improvement), or the
        radius fell below ``trust_min``."""
        feas = np.all(np.where(np.isfinite(self.g), self.g, -1.0) <= 0, axis=-1)
        # the first model's curvature, (|df|/delta) I, is a scale, not a measurement: its
        # prediction counts only once a secant pair has set the curvature
        return self.valid & feas & ((self.scaled & (self.pred < tol)) | (self.delta < trust_min))
