"""Dryden turbulence (MIL-F-8785C, section 3.7; the same forms in MIL-HDBK-1797): filtered white
noise for the gust velocities u_g, v_g, w_g (ft/s, body axes) and the roll gust p_g (rad/s).

Spectra (one-sided, rad/s of temporal frequency, frozen turbulence at the true airspeed V, so
``integral_0^inf Phi d omega = sigma^2``)::

    Phi_u = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u w / V)^2)
    Phi_v = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v w / V)^2) / (1 + (L_v w / V)^2)^2
    Phi_w = sigma_w^2 (L_w / (pi V)) (1 + 3 (L_w w / V)^2) / (1 + (L_w w / V)^2)^2
    Phi_p = sigma_w^2 / (V L_w) 0.8 (pi L_w / (4 b))^(1/3) / (1 + (4 b w / (pi V))^2)

realised by the filters (driven by unit-intensity white noise, whose one-sided spectrum is
``1/pi``: ``Phi = |H(j w)|^2 / pi``)::

    H_u = sigma_u sqrt(2 T_u) / (1 + T_u s)
    H_v = sigma_v sqrt(T_v) (1 + sqrt(3) T_v s) / (1 + T_v s)^2      (T = L / V)
    H_w = sigma_w sqrt(T_w) (1 + sqrt(3) T_w s) / (1 + T_w s)^2
    H_p = sigma_w sqrt(0.8 pi / (V L_w)) (pi L_w / (4 b))^(1/6) / (1 + (4 b / (pi V)) s)

Scale lengths and intensities at low altitude (MIL-F-8785C 3.7.3.4, h in ft, ``10 <= h <=
1000``): ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``; ``sigma_w = 0.1 W20``,
``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``, with ``W20`` the wind speed at
20 ft: 15 kt light, 30 kt moderate, 45 kt severe (``parameters.TURBULENCE_KT``). Above 1000 ft
the standard's medium/high-altitude intensities come from exceedance-probability tables that
are not implemented: a config or a run outside ``parameters.TURBULENCE_ALTITUDE_FT`` is
refused. The scale lengths are the full-scale atmosphere's, as NASA flies the 5.5% GTM T2 in
the real atmosphere; ``b`` is the model's span. The gusts are taken in body axes (the standard
gives them along the flight path; at the study's trims alpha is a few degrees).

The filter states are part of the closed loop's ODE (``closed_loop._loop``); the noise is held
over each step with variance ``1/dt`` (a zero-order hold of unit-intensity white noise), so the
spectra hold below about ``1/(5 dt)`` rad/s.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

KT = 1.6878098571011957  # ft/s per knot
N_STATES = 6  # u: 1, v: 2, w: 2, p: 1
N_NOISE = 4


class Dryden(NamedTuple):
    """``x_dot = A x + B n``, gusts ``[u_g, v_g, w_g, p_g] = C x`` for unit-intensity noise n."""

    A: Array  # (6, 6)
    B: Array  # (6, 4)
    C: Array  # (4, 6)


class Scales(NamedTuple):
    sigma: Array  # (3,) sigma_u, sigma_v, sigma_w, ft/s
    length: Array  # (3,) L_u, L_v, L_w, ft


def low_altitude_scales(altitude_ft, w20_kt) -> Scales:
    """MIL-F-8785C's low-altitude scale lengths and intensities (module docstring)."""
    h = jnp.asarray(altitude_ft, jnp.float64)
    f = 0.177 + 0.000823 * h
    L_uv = h / f**1.2
    sw = 0.1 * jnp.asarray(w20_kt, jnp.float64) * KT
    suv = sw / f**0.4
    return Scales(jnp.stack([suv, suv, sw]), jnp.stack([L_uv, L_uv, h]))


def _second_order(T, sigma):
    """``sigma sqrt(T) (1 + sqrt(3) T s) / (1 + T s)^2`` in controllable form (2 states)."""
    a = jnp.array([[0.0, 1.0], [0.0, 0.0]]) + jnp.zeros((2, 2))
    a = a.at[1, 0].set(-1.0 / T**2).at[1, 1].set(-2.0 / T)
    b = jnp.array([0.0, 1.0])
    k = sigma * jnp.sqrt(T) / T**2
    c = k * jnp.stack([1.0, jnp.sqrt(3.0) * T])
    return a, b, c


def dryden(V_fps, altitude_ft, w20_kt, span_ft) -> Dryden:
    """The four filters at airspeed V (ft/s), altitude (ft), intensity W20 (kt), span b (ft)."""
    V = jnp.asarray(V_fps, jnp.float64)
    sc = low_altitude_scales(altitude_ft, w20_kt)
    T = sc.length / V
    A = jnp.zeros((N_STATES, N_STATES))
    B = jnp.zeros((N_STATES, N_NOISE))
    C = jnp.zeros((N_NOISE, N_STATES))
    # u: one state
    A = A.at[0, 0].set(-1.0 / T[0])
    B = B.at[0, 0].set(1.0)
    C = C.at[0, 0].set(sc.sigma[0] * jnp.sqrt(2.0 * T[0]) / T[0])
    # v, w: two states each
    for k, (i, j) in ((1, (1, 2)), (2, (3, 4))):
        a, b, c = _second_order(T[k], sc.sigma[k])
        A = A.at[i : j + 1, i : j + 1].set(a)
        B = B.at[i : j + 1, k].set(b)
        C = C.at[k, i : j + 1].set(c)
    # p: one state, time constant 4 b / (pi V)
    b = jnp.asarray(span_ft, jnp.float64)
    Tp = 4.0 * b / (jnp.pi * V)
    Lw = sc.length[2]
    gain = sc.sigma[2] * jnp.sqrt(0.8 * jnp.pi / (V * Lw)) * (jnp.pi * Lw / (4.0 * b)) ** (1 / 6)
    A = A.at[5, 5].set(-1.0 / Tp)
    B = B.at[5, 3].set(1.0)
    C = C.at[3, 5].set(gain / Tp)
    return Dryden(A, B, C)


def spectra(w, V_fps, altitude_ft, w20_kt, span_ft) -> Array:
    """The standard's one-sided spectra ``[Phi_u, Phi_v, Phi_w, Phi_p]`` at ``w`` (rad/s),
    written from MIL-F-8785C's forms (not from the filters): (4, len(w))."""
    w = jnp.asarray(w, jnp.float64)
    V = jnp.asarray(V_fps, jnp.float64)
    sc = low_altitude_scales(altitude_ft, w20_kt)
    (su, sv, sw), (Lu, Lv, Lw) = sc.sigma, sc.length
    b = jnp.asarray(span_ft, jnp.float64)
    pu = su**2 * (2 * Lu / (jnp.pi * V)) / (1 + (Lu * w / V) ** 2)

    def lateral(s, L):
        x = (L * w / V) ** 2
        return s**2 * (L / (jnp.pi * V)) * (1 + 3 * x) / (1 + x) ** 2

    pp = (
        sw**2
        / (V * Lw)
        * 0.8
        * (jnp.pi * Lw / (4 * b)) ** (1 / 3)
        / (1 + (4 * b * w / (jnp.pi * V)) ** 2)
    )
    return jnp.stack([pu, lateral(sv, Lv), lateral(sw, Lw), pp])
