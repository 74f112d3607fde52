"""The simulated side of a delay margin: whether a run diverges, and the smallest delay that
makes it (the tuner's checks and the studies share these; issue 17 item 7, issue 19 item 5).

- ``diverged(cfg, traj, axes)``: a run left its bounds, or the derivative of the rate error on
  any watched axis oscillates more in the last 1.5 s than 1.5-3 s after the doublet's end (the
  oscillation grows). Needs ``duration_s >= doublet end + 4.5 s`` and ``save_every = 1``.
- ``delay_bisection``: a batched bisection in log(delay) from one wide bracket: one batch per
  halving. Fast, but the simulated margin need not be monotone in the delay (a run can diverge
  at 50 ms and be stable at 75 ms), and then a bisection can report a stable delay beyond the
  first unstable one.
- ``first_unstable_delay``: every delay of a grid run as one batch; the smallest one that
  diverges and the largest stable one below it, narrowed by bisections. Right where the margin
  is not monotone, to the grid's spacing.

Rows are run parameters (dicts for ``default_params``: the design's learning rates and a
scenario's condition); each call simulates all rows at their delays in one ``simulate_batch``.
"""

from __future__ import annotations

import numpy as np

from ._params import default_params, stack_params
from ._simulate import simulate_batch

Q = 1  # pitch axis


def doublet_end(cfg) -> float:
    """The time the pitch doublet ends, s."""
    return cfg.doublet_start_s + 2.0 * cfg.doublet_half_period_s


def rate_error_derivative(traj, axis=Q):
    """``(t, d omega_e / dt)`` of ``axis`` from a trajectory's history."""
    h = traj.history
    t = np.asarray(h.t[0])
    e = np.asarray(h.omega_ref[..., axis] - h.omega[..., axis])
    return t, np.gradient(e, t[1] - t[0], axis=-1)


def diverged(cfg, traj, axes=(Q,)):
    """Per run: left its bounds, or the rate error's derivative on any of ``axes`` (default
    pitch) oscillates more in the last 1.5 s than 1.5-3 s after the doublet's end (growing)."""
    status = np.asarray(traj.metrics.status)
    out = status != 0
    te = doublet_end(cfg)
    for axis in axes:
        t, y = rate_error_derivative(traj, axis)
        early = np.max(np.abs(y[:, (t >= te + 1.5) & (t < te + 3.0)]), axis=-1)
        late = np.max(np.abs(y[:, t >= t[-1] - 1.5]), axis=-1)
        out = out | ~(late <= early)
    return out


def diverges_at(cfg, rows, delays, axes=(Q,)):
    """Whether each row (run parameters) diverges at its delay (s): one batch."""
    ps = [default_params(cfg, delay_s=float(d), **r) for d, r in zip(delays, rows, strict=True)]
    return diverged(cfg, simulate_batch(cfg, stack_params(ps)), axes)


def delay_bisection(cfg, rows, iterations=7, lo=1e-4, hi=None, axes=(Q,)):
    """Batched bisection in log(delay) per row over ``[lo, hi]`` (``hi`` default
    ``cfg.delay_max_s``); returns ``(lo, hi, trace)``, ``hi`` inf where the bracket's top is
    stable (the margin is above it)."""
    n = len(rows)
    lo = np.full(n, lo)
    hi = np.full(n, cfg.delay_max_s if hi is None else hi)
    trace = []
    hi_div = diverges_at(cfg, rows, hi, axes)  # the bracket's top must diverge
    for _ in range(iterations):
        mid = np.sqrt(lo * hi)
        div = diverges_at(cfg, rows, mid, axes)
        trace.append({"delay": mid.tolist(), "diverged": div.tolist()})
        hi = np.where(div, mid, hi)
        lo = np.where(div, lo, mid)
    hi = np.where(hi_div, hi, np.inf)
    return lo, hi, trace


def first_unstable_delay(cfg, rows, scan, iterations=0, axes=(Q,)):
    """``(lo, hi)`` per row: the smallest delay on the grid ``scan`` (ascending, s) whose run
    diverges, and the largest stable one below it (0 where the first diverges), narrowed by
    ``iterations`` bisections (batched). ``hi`` is inf where no scanned delay diverges (``lo``
    the last one). All rows x delays of the scan are one batch."""
    scan = np.asarray(scan, np.float64)
    n, k = len(rows), scan.size
    grid = np.repeat(scan[None], n, 0)
    div = diverges_at(cfg, [r for r in rows for _ in range(k)], grid.ravel(), axes).reshape(n, k)
    first = np.where(div.any(-1), np.argmax(div, -1), k)
    lo = np.where(first > 0, scan[np.maximum(first - 1, 0)], 0.0)
    hi = np.where(first < k, scan[np.minimum(first, k - 1)], np.inf)
    live = np.isfinite(hi) & (first > 0)
    for _ in range(iterations):
        mid = np.where(live, 0.5 * (lo + hi), 0.0)
        d = diverges_at(cfg, rows, mid, axes)
        hi = np.where(live & d, mid, hi)
        lo = np.where(live & ~d, mid, lo)
    return lo, hi
