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
- ``delay_checks``: both, and the run at one more delay (a limit), sharing their batches: the
  bracket's top, the grid and the limit in one batch, then each halving of the bisection and
  of the scan's bracket in one batch (``iterations + 1`` batches instead of ``2 iterations +
  3``; the same decisions, every run being the same run however it is batched).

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
    t = np.asarray(h.t)[0]
    e = np.asarray(h.omega_ref)[..., axis] - np.asarray(h.omega)[..., axis]  # NumPy: no
    # small JAX programs compiled for each batch shape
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
    """Whether each row (run parameters) diverges at its delay (s): one batch. Each distinct
    row's parameters are built once (the searches repeat a row at many delays), its delay set
    per run; the batch is checked against ``cfg`` (``delay_max_s``) as one."""
    built, ps = {}, []
    for d, r in zip(delays, rows, strict=True):
        key = repr(sorted(r.items()))
        if key not in built:
            built[key] = default_params(cfg, delay_s=0.0, **r)
        base = built[key]
        ps.append(base._replace(delay_s=np.asarray(float(d), base.delay_s.dtype)))  # host: stacked
    return diverged(cfg, simulate_batch(cfg, stack_params(ps, cfg)), axes)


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
    lo, hi, live = _grid_bracket(scan, div)
    for _ in range(iterations):
        mid = np.where(live, 0.5 * (lo + hi), 0.0)
        d = diverges_at(cfg, rows, mid, axes)
        hi = np.where(live & d, mid, hi)
        lo = np.where(live & ~d, mid, lo)
    return lo, hi


def _grid_bracket(scan, div):
    """Per row of ``div`` (rows x the ascending ``scan``: diverged): the largest stable delay
    below the first that diverges (0 where the first does), that first one (inf where none
    does), and whether the bracket can be narrowed (both ends real)."""
    k = scan.size
    first = np.where(div.any(-1), np.argmax(div, -1), k)
    lo = np.where(first > 0, scan[np.maximum(first - 1, 0)], 0.0)
    hi = np.where(first < k, scan[np.minimum(first, k - 1)], np.inf)
    return lo, hi, np.isfinite(hi) & (first > 0)


def delay_checks(cfg, rows, scan, iterations=0, limit=None, lo=1e-3, hi=None, axes=(Q,)):
    """``delay_bisection(cfg, rows, iterations, lo, hi)``, ``first_unstable_delay(cfg, rows,
    scan, iterations)`` and ``diverges_at`` the delay ``limit`` (default the scan's last),
    with their runs batched together: a dict of per-row ``bisected_lo``, ``bisected_hi``,
    ``first_unstable_lo``, ``first_unstable_hi`` and ``diverges_at_limit``."""
    scan = np.asarray(scan, np.float64)
    n, k = len(rows), scan.size
    limit = scan[-1] if limit is None else float(limit)
    b_lo = np.full(n, lo)
    b_hi = np.full(n, cfg.delay_max_s if hi is None else hi)
    first = np.concatenate([b_hi[:, None], np.repeat(scan[None], n, 0), np.full((n, 1), limit)], 1)
    div = diverges_at(cfg, [r for r in rows for _ in range(k + 2)], first.ravel(), axes)
    div = np.asarray(div).reshape(n, k + 2)
    top_div, at_limit = div[:, 0], div[:, k + 1]
    f_lo, f_hi, live = _grid_bracket(scan, div[:, 1 : k + 1])
    for _ in range(iterations):
        b_mid = np.sqrt(b_lo * b_hi)
        f_mid = np.where(live, 0.5 * (f_lo + f_hi), 0.0)
        d = np.asarray(diverges_at(cfg, [*rows, *rows], np.concatenate([b_mid, f_mid]), axes))
        db, df = d[:n], d[n:]
        b_hi, b_lo = np.where(db, b_mid, b_hi), np.where(db, b_lo, b_mid)
        f_hi, f_lo = np.where(live & df, f_mid, f_hi), np.where(live & ~df, f_mid, f_lo)
    return {"bisected_lo": b_lo, "bisected_hi": np.where(top_div, b_hi, np.inf),
            "first_unstable_lo": f_lo, "first_unstable_hi": f_hi,
            "diverges_at_limit": at_limit}  # fmt: skip
