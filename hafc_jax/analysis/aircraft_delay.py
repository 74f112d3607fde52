"""The aircraft loop's delay margin as a constraint: its value and its derivative with respect to
the adaptive coupling ``(g, c)`` of each axis (issue 20 item 2: ``hafc tune``'s
``predictor = "closed_loop"``).

The value is ``aircraft_margins``' delay margin of one delay on all three surfaces (the run's
``delay_s``), 0 where the undelayed closed loop is unstable, ``inf`` where no eigen-locus of the
loop crosses the unit circle.

The derivative, by the implicit function theorem. At the margin ``tau*`` and its frequency
``w*`` the delayed loop has a root on the imaginary axis::

    F(w, tau; theta) = det(I + e^{-j w tau} L(jw; theta)) = 0        (L broken at the inputs)

two real equations (``Re F``, ``Im F``) in the two unknowns ``(w, tau)``; where the crossing is
simple (the 2 x 2 Jacobian ``J = d(Re F, Im F)/d(w, tau)`` invertible),
``d(w, tau)/d theta = -J^-1 dF/d theta``. ``theta`` are the six couplings ``g_p, g_q, g_r,
c_p, c_q, c_r``; only the controller's ``Ac``, ``Bc`` depend on them (``aircraft_loop.
controller_part``), through ``build(g, c)``. Each partial of ``F`` is a central difference at the
one point ``(w*, tau*)`` (``F`` is analytic there: the error is O(h^2) with ``h`` ``REL_STEP``
relative, about 1e-10); no margin is searched again. The derivative is that of the crossing
that sets the margin: where two crossings swap (a kink of the minimum) it is one side's.
Rows with no crossing or an unstable loop get 0 (the margin is flat there).
"""

from __future__ import annotations

import numpy as np

from . import aircraft_loop as al
from . import aircraft_margins as am
from . import mimo_margins as mm

REL_STEP = 1e-5  # central differences of F: relative to w and tau; to max(|x|, 1) for g and c


def delay_margin(parts: al.LoopParts, w=mm.W_GRID, chunk: int = am.CHUNK):
    """``(tau (N,), freq (N,))``: the delay margin of one delay on all surfaces (0 where the
    undelayed loop is unstable; ``inf``, freq nan, where no locus crosses the unit circle)."""
    n = parts.Ap.shape[0]
    tau, freq = np.empty(n), np.empty(n)
    for a in range(0, n, chunk):
        rows = am._rows(parts, slice(a, a + chunk))
        m = rows.Ap.shape[0]
        t, f = mm.common_delay_margin(am._responder(rows, "inputs"), m, w)
        stable = am._eigen(rows)[1] <= am.STABLE_TOL  # the growth rate, as analyse's
        tau[a : a + m] = np.where(stable, t, 0.0)
        freq[a : a + m] = np.where(stable, f, np.nan)
    return tau, freq


def characteristic(parts: al.LoopParts, w, tau) -> np.ndarray:
    """``F = det(I + e^{-j w tau} L(jw))`` (N,) at one frequency ``w`` (N,) and extra delay
    ``tau`` (N,) per row (``L`` with the parts' own delay)."""
    P, K = al.part_responses(parts, np.asarray(w, np.float64)[:, None])
    L = al.loop_of(P, K, "inputs")[:, 0]
    M = np.exp(-1j * w * tau)[:, None, None] * L
    return np.linalg.det(np.eye(3) + M)


def _step(x, floor):
    return REL_STEP * np.maximum(np.abs(x), floor)


def _central(fun, x, floor):
    h = _step(x, floor)
    return (fun(x + h) - fun(x - h)) / (2 * h)


def delay_margin_sensitivity(build, g, c, w=mm.W_GRID):
    """``(tau (N,), freq (N,), dtau_dg (N, 3), dtau_dc (N, 3))`` of the loops ``build(g, c)``
    (a function of the couplings (N, 3) each returning ``aircraft_loop.LoopParts``)."""
    g, c = (np.array(x, np.float64) for x in (g, c))
    parts = build(g, c)
    tau, freq = delay_margin(parts, w)
    n = tau.size
    grads = np.zeros((2, n, 3))  # d tau / d g, d tau / d c
    live = np.flatnonzero(np.isfinite(tau) & (tau > 0))
    if live.size == 0:
        return tau, freq, grads[0], grads[1]
    sub = am._rows(parts, live)
    wl, tl = freq[live], tau[live]
    Fw = _central(lambda v: characteristic(sub, v, tl), wl, 1e-12)
    Ft = _central(lambda v: characteristic(sub, wl, v), tl, 1e-12)
    J = np.stack([np.stack([Fw.real, Ft.real], -1), np.stack([Fw.imag, Ft.imag], -1)], -2)
    for which in range(2):
        for axis in range(3):

            def F_of(v, which=which, axis=axis):
                gc = np.stack([g, c])
                gc[which, live, axis] = v
                return characteristic(am._rows(build(gc[0], gc[1]), live), wl, tl)

            Fp = _central(F_of, (g, c)[which][live, axis], 1.0)
            d = -np.linalg.solve(J, np.stack([Fp.real, Fp.imag], -1)[..., None])[..., 0]
            grads[which, live, axis] = d[:, 1]
    return tau, freq, grads[0], grads[1]
