"""The linearised closed loop of a run: the aircraft, its actuators, the inversion, PI and the
adaptive laws' bounded linear models, the three axes coupled (issue 20).

The paper's analysis (``transition.py``) assumes the inversion makes each axis ``omega_dot = v``;
here the plant is the run's own aircraft linearised at its trim (``A``, ``B``: 8 states
``[V, alpha, beta, p, q, r, phi, theta]``, 3 surfaces), the inversion uses the controller's
nominal model (``A1*``, ``A2*``, ``B*``), so the mismatch and the coupling between axes are in.
Two parts, each a state-space system, batched over a leading axis (NumPy, CPU)::

    plant + actuators P:   states [s (8), delta (3)],  input u (surface commands, deviations),
                           output y = [omega (3), x = (V, alpha, beta) deviations (3)]
        s_dot = A s + B delta,  delta_dot = (u - delta) / tau     (tau = 0: delta = u)
    controller K:          states [xi (3), w (3)],  input y,  output u
        xi_dot = omega_e = -omega                                 (reference command zero)
        w_dot  = -g (p12 xi + p22 omega_e) - c w                  (per axis, the law's coupling)
        u      = B*^+ (K_p omega_e + K_i xi - w - A1* omega - A2* x)

``B*^+ = (B*^T B* + f^2 I)^-1 B*^T`` is the controller's guarded inverse (``control/_inversion``)
with its floor ``f``. ``(g, c)`` is the coupling of the run's laws (``coupling.coupling_of``:
``g = Gamma alpha0``, ``c = Gamma mu gamma`` for the direct law, and so on), with the PE levels
the run measured; ``g = c = 0`` is the loop without adaptation. The reference model is left
out: with the command at zero its states stay at zero (it is outside every loop, so no margin
and no closed-loop eigenvalue but its own ``-a`` depend on it). Rate limits and position limits
are not linear and are not in.

Where a loop is broken (``loop_response``):

- ``"inputs"``: at the actuator inputs (where ``delay_s`` acts): ``L = -K P`` (3 x 3);
- ``"rates"``: at the rate sensors, the air-data feedback closed: ``L = -P_w (I - K_x P_x)^-1
  K_w`` (``P_w``, ``P_x`` the rows of P to omega and x; ``K_w``, ``K_x`` K's columns).

A transport delay ``tau_d`` on the surface commands multiplies P by ``exp(-j w tau_d)`` (exact).
Both use negative feedback: the loop is closed by ``I + L``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

WHERE = ("inputs", "rates")


class LoopParts(NamedTuple):
    """The plant P (with actuators) and the controller K, each a state-space system; every
    leaf has the batch's leading axes."""

    Ap: np.ndarray  # (..., n, n)
    Bp: np.ndarray  # (..., n, 3)
    Cp: np.ndarray  # (..., 6, n)
    Ac: np.ndarray  # (..., 6, 6)
    Bc: np.ndarray  # (..., 6, 6)
    Cc: np.ndarray  # (..., 3, 6)
    Dc: np.ndarray  # (..., 3, 6)
    delay_s: np.ndarray  # (...,) transport delay on the surface commands


def _f(x):
    return np.asarray(x, np.float64)


def pi_pb(kp, ki):
    """``(p12, p22)`` per axis: ``P b`` of Eq. (16) for diagonal gains (closed form of
    ``lyapunov.pi_lyapunov``: ``P`` solves ``A^T P + P A = -I``)."""
    kp, ki = np.broadcast_arrays(_f(kp), _f(ki))
    p12 = 1.0 / (2.0 * ki)
    p22 = (1.0 + ki) / (2.0 * kp * ki)
    return p12, p22


def plant_part(A, B, tau_s):
    """``(Ap, Bp, Cp)`` of the aircraft with a first-order actuator per surface (time constant
    ``tau_s``, (...,); 0 for none). The actuator states are included either way (with ``tau = 0``
    they are dropped), so every row of a batch has the same size only for one actuator kind."""
    A, B = _f(A), _f(B)
    tau = _f(tau_s)
    batch = np.broadcast_shapes(A.shape[:-2], B.shape[:-2], tau.shape)
    A = np.broadcast_to(A, (*batch, 8, 8))
    B = np.broadcast_to(B, (*batch, 8, 3))
    Cs = np.zeros((6, 8))
    Cs[0:3, 3:6] = np.eye(3)  # omega = [p, q, r]
    Cs[3:6, 0:3] = np.eye(3)  # x = [V, alpha, beta]
    if np.all(tau == 0):
        return A.copy(), B.copy(), np.broadcast_to(Cs, (*batch, 6, 8)).copy()
    if np.any(tau <= 0):
        raise ValueError("actuator time constants must be all > 0 (first order) or all 0 (none)")
    inv = np.broadcast_to(1.0 / tau, batch)[..., None, None]
    Ap = np.zeros((*batch, 11, 11))
    Ap[..., :8, :8] = A
    Ap[..., :8, 8:] = B
    Ap[..., 8:, 8:] = -np.eye(3) * inv
    Bp = np.zeros((*batch, 11, 3))
    Bp[..., 8:, :] = np.eye(3) * inv
    Cp = np.zeros((*batch, 6, 11))
    Cp[..., :, :8] = Cs
    return Ap, Bp, Cp


def guarded_inverse(Bs, floor):
    """``(B*^T B* + f^2 I)^-1 B*^T``: the linear map of the controller's guarded solve."""
    Bs = _f(Bs)
    f2 = _f(floor)[..., None, None] ** 2
    M = np.swapaxes(Bs, -1, -2) @ Bs + f2 * np.eye(3)
    return np.linalg.solve(M, np.swapaxes(Bs, -1, -2))


def controller_part(A1s, A2s, Bs, floor, kp, ki, g, c):
    """``(Ac, Bc, Cc, Dc)`` of the controller (module docstring); kp, ki, g, c per axis
    (..., 3) or broadcastable."""
    Binv = guarded_inverse(Bs, floor)
    A1s, A2s = _f(A1s), _f(A2s)
    batch = np.broadcast_shapes(Binv.shape[:-2], A1s.shape[:-2], A2s.shape[:-2])
    kp, ki, g, c = (np.broadcast_to(_f(v), (*batch, 3)) for v in (kp, ki, g, c))
    p12, p22 = pi_pb(kp, ki)
    diag = _diag
    Ac = np.zeros((*batch, 6, 6))
    Ac[..., 3:, 0:3] = diag(-g * p12)
    Ac[..., 3:, 3:] = diag(-c)
    Bc = np.zeros((*batch, 6, 6))
    Bc[..., 0:3, 0:3] = -np.eye(3)
    Bc[..., 3:, 0:3] = diag(g * p22)
    Cc = Binv @ np.concatenate([diag(ki), np.broadcast_to(-np.eye(3), (*batch, 3, 3))], -1)
    Dc = Binv @ np.concatenate([-diag(kp) - A1s, np.broadcast_to(-A2s, (*batch, 3, 3))], -1)
    return Ac, Bc, Cc, Dc


def _diag(v):
    out = np.zeros((*v.shape, v.shape[-1]))
    idx = np.arange(v.shape[-1])
    out[..., idx, idx] = v
    return out


def loop_parts(A, B, controller, tau_s=0.0, delay_s=0.0) -> LoopParts:
    """Both parts of the linearised loop (module docstring), batched over the leading axes:
    the plant's from ``A, B`` and the actuator lag ``tau_s``, the controller's ``(Ac, Bc, Cc,
    Dc)`` as ``controller_part`` gives them."""
    Ap, Bp, Cp = plant_part(A, B, tau_s)
    Ac, Bc, Cc, Dc = controller
    batch = np.broadcast_shapes(Ap.shape[:-2], Ac.shape[:-2], np.shape(delay_s))

    def grow(x, core):
        return np.broadcast_to(x, (*batch, *core)).copy()

    n = Ap.shape[-1]
    return LoopParts(
        Ap=grow(Ap, (n, n)), Bp=grow(Bp, (n, 3)), Cp=grow(Cp, (6, n)), Ac=grow(Ac, (6, 6)),
        Bc=grow(Bc, (6, 6)), Cc=grow(Cc, (3, 6)), Dc=grow(Dc, (3, 6)),
        delay_s=grow(_f(delay_s), ()),
    )  # fmt: skip


def closed_loop_matrix(parts: LoopParts) -> np.ndarray:
    """The undelayed closed loop's state matrix ``[[Ap + Bp Dc Cp, Bp Cc], [Bc Cp, Ac]]``,
    states ``[plant (8), actuators (3 or 0), xi (3), w (3)]``."""
    Ap, Bp, Cp, Ac, Bc, Cc, Dc, _ = parts
    top = np.concatenate([Ap + Bp @ Dc @ Cp, Bp @ Cc], -1)
    bottom = np.concatenate([Bc @ Cp, Ac], -1)
    return np.concatenate([top, bottom], -2)


def _response(a, b, c, d, w):
    """``C (j w I - A)^-1 B + D`` at frequencies ``w`` (..., nw) -> (..., nw, p, m)."""
    n = a.shape[-1]
    s = 1j * _f(w)[..., None, None] * np.eye(n) - a[..., None, :, :]
    x = np.linalg.solve(s, np.broadcast_to(b[..., None, :, :], (*s.shape[:-1], b.shape[-1])))
    out = c[..., None, :, :] @ x
    return out if d is None else out + d[..., None, :, :]


def part_responses(parts: LoopParts, w):
    """``(P(jw) with the delay, K(jw))``: (..., nw, 6, 3) and (..., nw, 3, 6)."""
    w = _f(w)
    P = _response(parts.Ap, parts.Bp, parts.Cp, None, w)
    P = P * np.exp(-1j * w * parts.delay_s[..., None])[..., None, None]
    K = _response(parts.Ac, parts.Bc, parts.Cc, parts.Dc, w)
    return P, K


def loop_response(parts: LoopParts, w, where: str = "inputs") -> np.ndarray:
    """``L(jw)`` (..., nw, 3, 3) of the loop broken at ``where`` (``WHERE``); ``w`` (nw,) or
    (..., nw) per row."""
    if where not in WHERE:
        raise ValueError(f"unknown loop break {where!r}; expected one of {WHERE}")
    return loop_of(*part_responses(parts, w), where)


def loop_of(P, K, where: str = "inputs") -> np.ndarray:
    """``L`` broken at ``where`` from the parts' frequency responses (``part_responses``)."""
    if where not in WHERE:
        raise ValueError(f"unknown loop break {where!r}; expected one of {WHERE}")
    if where == "inputs":
        return -(K @ P)
    Pw, Px = P[..., 0:3, :], P[..., 3:6, :]
    Kw, Kx = K[..., :, 0:3], K[..., :, 3:6]
    inner = np.linalg.solve(np.eye(3) - Kx @ Px, Kw)
    return -(Pw @ inner)


def broken_state_space(parts: LoopParts, where: str = "inputs"):
    """``(A, B, C, D)`` of ``L`` broken at ``where`` (undelayed): the system whose frequency
    response ``loop_response`` gives, for checks against python-control and for export."""
    Ap, Bp, Cp, Ac, Bc, Cc, Dc, _ = parts
    n, batch = Ap.shape[-1], Ap.shape[:-2]
    if where == "inputs":  # u_in -> u_out = K P u_in; L = -that
        A = np.concatenate(
            [np.concatenate([Ap, np.zeros((*batch, n, 6))], -1),
             np.concatenate([Bc @ Cp, Ac], -1)], -2,
        )  # fmt: skip
        B = np.concatenate([Bp, np.zeros((*batch, 6, 3))], -2)
        C = -np.concatenate([Dc @ Cp, Cc], -1)
        return A, B, C, np.zeros((*batch, 3, 3))
    if where != "rates":
        raise ValueError(f"unknown loop break {where!r}; expected one of {WHERE}")
    Cw, Cx = Cp[..., 0:3, :], Cp[..., 3:6, :]
    Dw, Dx = Dc[..., :, 0:3], Dc[..., :, 3:6]
    Bw, Bx = Bc[..., :, 0:3], Bc[..., :, 3:6]
    A = np.concatenate(
        [np.concatenate([Ap + Bp @ Dx @ Cx, Bp @ Cc], -1),
         np.concatenate([Bx @ Cx, Ac], -1)], -2,
    )  # fmt: skip
    B = np.concatenate([Bp @ Dw, Bw], -2)
    C = -np.concatenate([Cw, np.zeros((*batch, 3, 6))], -1)
    return A, B, C, np.zeros((*batch, 3, 3))
