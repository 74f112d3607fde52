"""The NumPy port's linear rate plant and its loop (the linear speed baseline; the port's switch,
``numpy_port``, picks it for ``plant = "linear"``).

Same scheme as ``hafc_jax/closed_loop/_dynamics.py`` and ``_simulate.py``: the whole loop state
(plant, actuators, reference model, PI integral, direct weights, high-pass filters, metric
quadratures) is integrated by one classical RK4 step of ``dt``, the controller's algebraic output
is evaluated at every RK4 stage, the pilot command and the damage switch are sampled at the step
start, and a state that leaves the bounds (or turns non-finite) is frozen with a status code.
Only the numbers come from the package (``hafc_jax.closed_loop.build``: plant matrices,
trim, nominal model); the Lyapunov P is solved here in NumPy.

What the port implements (``port_model`` refuses anything else, so the speed ratio compares the
same computation; the correctness test checks the metrics against ``simulate``):

- ``plant = "linear"`` (either ``linear_model``), ``inversion_model = "nominal"``;
- ``controller = "continuous"``, ``command = "doublet"``;
- ``actuator = "first_order"`` (position and rate limits) or ``"ideal"``;
- direct law (15) with e-modification (``direct = true|false``), ``indirect = "none"``;
- batched ``gamma``, ``mu``, ``doublet_amplitude``, ``damage_case``; ``delay_s = 0`` and
  ``gyro_noise_std = 0`` only (the package evaluates its delay interpolation and draws the
  noise sample every step even then; the port skips that work, which favours NumPy);
- metrics: ISE, max error, HF fractions, saturated time, weight norms, status, failure time,
  PE levels; final W. No decimated history (the package records one; again NumPy's favour).

With ``indirect = "none"`` the revised model is the fixed nominal one, so the guarded inverse's
gain ``(B*^T B* + floor^2 I)^-1 B*^T`` is computed once (the package solves it at every stage).

Two flavours of one implementation (every function takes arrays with any leading batch shape):
``simulate_single`` (one run, arrays of shape (3,), (46, 3), ...; a Python loop over steps) and
``simulate_vectorised`` (the same step on a leading batch axis; a Python loop over steps only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._common import (
    N_BASIS,
    RK4_C,
    RK4_W,
    STATUS_DIVERGED,
    STATUS_NONFINITE,
    RunNumbers,
    UnsupportedConfig,
    loop_metrics,
    refusals,
    run_numbers,
    where_rows,
)

# flat state layout: [plant 8 | surfaces 3 | omega_m 3 | integral 3 | W 46*3 | hp 2 | quad 8]
# quad = [ise p, ise q, ise r, hf_q, energy_e, hf_e, pe_beta, pe_theta]
_SL = {}
_o = 0
for _name, _n in (
    ("plant", 8),
    ("surf", 3),
    ("omega_m", 3),
    ("integral", 3),
    ("W", N_BASIS * 3),
    ("hp", 2),
    ("quad", 8),
):
    _SL[_name] = slice(_o, _o + _n)
    _o += _n
N_STATE = _o


@dataclass(frozen=True)
class PortModel(RunNumbers):
    """Every number of the closed loop, host-side (NumPy float64)."""

    A_nominal: np.ndarray  # (8, 8)
    A_delta: np.ndarray  # (8, 8) damaged - nominal
    B_nominal: np.ndarray  # (8, 3)
    B_delta: np.ndarray
    A1s: np.ndarray  # (3, 3) nominal rate-form model of the inversion
    A2s: np.ndarray
    inv_gain: np.ndarray  # (3, 3) guarded inverse (B*^T B* + floor^2 I)^-1 B*^T
    surfaces_trim: np.ndarray  # (3,)
    V0: float
    alpha0: float
    beta0: float
    theta0: float
    phi0: float
    rho: float
    throttle: float
    rho_v2_trim: float
    first_order: bool


def check_supported(config) -> None:
    bad = []
    want = dict(
        plant="linear",
        inversion_model="nominal",
        controller="continuous",
        command="doublet",
        indirect="none",
    )
    bad += refusals(config, want)
    if config.delay_s != 0.0 or config.gyro_noise_std != 0.0:
        bad.append("delay_s / gyro_noise_std must be 0")
    if bad:
        raise UnsupportedConfig("NumPy port does not implement: " + "; ".join(bad))


def port_model(config) -> PortModel:
    """The numbers of ``config`` from the package's host-side build (plant, trim, nominal model)."""
    from hafc_jax.closed_loop import build

    check_supported(config)
    built = build(config)
    pp, model = built.plant_params, built.model
    f = lambda v: np.asarray(v, dtype=np.float64)  # noqa: E731
    An, Ad, Bn, Bd = f(pp.A_nominal), f(pp.A_damaged), f(pp.B_nominal), f(pp.B_damaged)
    A1s, A2s, Bs = An[3:6, 3:6], An[3:6, 0:3], Bn[3:6]
    floor = config.inversion_floor * np.linalg.norm(Bs)
    inv_gain = np.linalg.solve(Bs.T @ Bs + floor**2 * np.eye(3), Bs.T)
    V0, rho = float(f(pp.speed_trim)), float(f(pp.rho))
    if not np.allclose(f(model.surfaces_trim), f(pp.surfaces_trim)):
        raise UnsupportedConfig("model and plant trims differ")
    return PortModel(
        A_nominal=An,
        A_delta=Ad - An,
        B_nominal=Bn,
        B_delta=Bd - Bn,
        A1s=A1s,
        A2s=A2s,
        inv_gain=inv_gain,
        surfaces_trim=f(pp.surfaces_trim),
        V0=V0,
        alpha0=float(f(pp.alpha_trim)),
        beta0=float(f(pp.beta_trim)),
        theta0=float(f(pp.theta_trim)),
        phi0=float(f(pp.phi_trim)),
        rho=rho,
        throttle=float(f(pp.throttle)),
        rho_v2_trim=float(f(model.scales.rho_v2_trim)),
        first_order=config.actuator == "first_order",
        **run_numbers(config),
    )


def _outer_flat(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """kron of two (..., 3) vectors -> (..., 9)."""
    return (u[..., :, None] * v[..., None, :]).reshape(u.shape[:-1] + (9,))


def vector_field(m: PortModel, z, command, A, B, gamma, mu, in_window):
    """dz/dt (..., N_STATE) and the stage's signals (omega_e, u_cmd, applied, saturated, ePb)."""
    s = z[..., _SL["plant"]]
    surf = z[..., _SL["surf"]]
    omega_m = z[..., _SL["omega_m"]]
    integral = z[..., _SL["integral"]]
    W = z[..., _SL["W"]].reshape(z.shape[:-1] + (N_BASIS, 3))
    hp = z[..., _SL["hp"]]
    batch = z.shape[:-1]

    # measurement of the linear plant
    omega, x = s[..., 3:6], s[..., 0:3]
    V = m.V0 + s[..., 0]
    alpha = m.alpha0 + s[..., 1]
    beta = m.beta0 + s[..., 2]
    cb = np.cos(beta)
    uvw = V[..., None] * np.stack([np.cos(alpha) * cb, np.sin(beta), np.sin(alpha) * cb], -1)
    theta = m.theta0 + s[..., 7]
    phi = m.phi0 + s[..., 6]

    # reference model (5), error, PI (6)
    d_omega_m = -m.a * (omega_m - command)
    omega_e = omega_m - omega
    ePb = integral @ m.Pb[:3] + omega_e @ m.Pb[3:]
    u_e = m.kp * omega_e + m.ki * integral

    # sigma-pi basis beta_d (C1..C6), C3 from the actual surfaces
    qn = m.rho * V**2 / m.rho_v2_trim
    one = np.ones(batch)
    one_ab = np.stack([one, alpha, beta], -1)
    beta_d = m.basis_gain * np.concatenate(
        [
            qn[..., None] * np.stack([one, alpha, beta, alpha**2, beta**2, alpha * beta], -1),
            qn[..., None] * _outer_flat(omega, one_ab),
            qn[..., None] * _outer_flat(surf, one_ab),
            _outer_flat(omega, omega),
            _outer_flat(omega, uvw / m.V0),
            np.stack([one, theta, phi, np.full(batch, m.throttle)], -1),
        ],
        -1,
    )

    # inversion (3) through the nominal model, guarded inverse precomputed
    if m.direct:
        u_d = np.einsum("...k,...kj->...j", beta_d, W)
    else:
        u_d = np.zeros_like(omega)
    omega_dot_d = d_omega_m + u_e - u_d
    rhs = omega_dot_d - omega @ m.A1s.T - x @ m.A2s.T
    u_cmd = m.surfaces_trim + rhs @ m.inv_gain.T

    # actuators (delay 0: the delayed command is the command) and plant
    lim = m.position_limit
    sat = (u_cmd < -lim) | (u_cmd > lim)
    if m.first_order:
        target = np.clip(u_cmd, -lim, lim)
        d_surf = np.clip((target - surf) / m.tau, -m.rate_limit, m.rate_limit)
        applied = surf
    else:
        applied = np.clip(u_cmd, -lim, lim)
        d_surf = np.zeros_like(surf)
    surf_dev = applied - m.surfaces_trim
    d_plant = np.einsum("...ij,...j->...i", A, s) + np.einsum("...ij,...j->...i", B, surf_dev)
    d_integral = np.where(sat, 0.0, omega_e)

    # direct law (15) with e-modification
    if m.direct:
        norm = np.sqrt(np.sum(ePb**2, -1))
        g = gamma[..., None, :]  # (..., 1, 3): each axis' column its own rate
        dW = -g * (
            beta_d[..., :, None] * ePb[..., None, :] + (mu * norm[..., None])[..., None, :] * W
        )
        dW = dW.reshape(batch + (N_BASIS * 3,))
    else:
        dW = np.zeros(batch + (N_BASIS * 3,))

    # metric filters and quadratures (Theta of the reduced basis for the PE level alpha1)
    elev_dev = applied[..., 1] - m.surfaces_trim[1]
    y_q = omega_e[..., 1] - hp[..., 0]
    y_e = elev_dev - hp[..., 1]
    d_hp = m.hf_cutoff * np.stack([y_q, y_e], -1)
    beta_sq = np.sum(beta_d**2, -1)
    theta_sq = np.sum(omega**2, -1) + np.sum(x**2, -1) + np.sum(surf_dev**2, -1)
    d_quad = np.concatenate(
        [
            omega_e**2,
            np.stack([y_q**2, elev_dev**2, y_e**2, in_window * beta_sq, in_window * theta_sq], -1),
        ],
        -1,
    )
    dz = np.concatenate([d_plant, d_surf, d_omega_m, d_integral, dW, d_hp, d_quad], -1)
    return dz, (omega_e, u_cmd, applied, sat, ePb)


def _as_batch(params: Any, batch_shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    """LearningParams (or a mapping) -> float arrays of ``batch_shape``; refuse unsupported."""
    get = params._asdict() if hasattr(params, "_asdict") else dict(params)
    out = {}
    for k in ("doublet_amplitude", "damage_case", "delay_s", "gyro_noise_std"):
        out[k] = np.broadcast_to(np.asarray(get[k], dtype=np.float64), batch_shape)
    for k in ("gamma", "mu"):  # per axis: (..., 3)
        cols = [
            np.broadcast_to(np.asarray(get[f"{k}_{a}"], np.float64), batch_shape) for a in "pqr"
        ]
        out[k] = np.stack(cols, -1)
    if np.any(out["delay_s"] != 0) or np.any(out["gyro_noise_std"] != 0):
        raise UnsupportedConfig("NumPy port: delay_s and gyro_noise_std must be 0")
    return out


def _run(m: PortModel, p: dict[str, np.ndarray], batch: tuple[int, ...]) -> dict[str, np.ndarray]:
    dt = m.dt
    z = np.zeros(batch + (N_STATE,))
    z[..., _SL["surf"]] = m.surfaces_trim
    status = np.zeros(batch, dtype=np.int32)
    max_err = np.zeros(batch + (3,))
    sat_steps = np.zeros(batch)
    wd_peak = np.zeros(batch)
    gamma_sup = np.zeros(batch + (3,))
    gamma_norm_sup = np.zeros(batch)
    window_steps = np.zeros(batch)
    failure_time = np.full(batch, np.inf)
    damaged = (p["damage_case"] != 0).astype(float)
    w0, w1 = m.pe_window
    Wsl = _SL["W"]

    for i in range(m.n_steps):
        t = i * dt
        up = (t >= m.doublet_start) & (t < m.doublet_start + m.doublet_half)
        down = (t >= m.doublet_start + m.doublet_half) & (t < m.doublet_start + 2 * m.doublet_half)
        q_cmd = p["doublet_amplitude"] * (float(up) - float(down))
        command = np.stack([0.0 * q_cmd, q_cmd, 0.0 * q_cmd], -1)
        on = float(t >= m.damage_onset) * damaged
        A = m.A_nominal + on[..., None, None] * m.A_delta
        B = m.B_nominal + on[..., None, None] * m.B_delta
        in_window = float((t >= w0) & (t < w1))

        k = np.zeros_like(z)
        incr = np.zeros_like(z)
        s1 = None
        for c, w in zip(RK4_C, RK4_W, strict=True):
            k, sig = vector_field(
                m, z + (c * dt) * k, command, A, B, p["gamma"], p["mu"], in_window
            )
            if s1 is None:
                s1 = sig
            incr = incr + w * k
        z_new = z + dt * incr
        omega_e, u_cmd, applied, sat, ePb = s1
        if not m.first_order:  # positions for beta_d's C3: the last applied command
            z_new[..., _SL["surf"]] = applied

        s_new = z_new[..., _SL["plant"]]
        finite = np.all(np.isfinite(z_new), -1) & np.all(np.isfinite(u_cmd), -1)
        inside = np.all(np.abs(s_new[..., 3:6]) <= m.bound_rate, -1)
        inside &= np.all(np.abs(s_new[..., 1:3]) <= m.bound_angle, -1)
        inside &= np.abs(s_new[..., 0]) <= m.bound_speed_fraction * m.V0
        inside &= np.sqrt(np.sum(z_new[..., Wsl] ** 2, -1)) <= m.bound_weight
        code = np.where(finite, np.where(inside, 0, STATUS_DIVERGED), STATUS_NONFINITE)
        was_ok = status == 0
        now_ok = was_ok & (code == 0)

        # accumulators from the state at t_k
        wd = np.sqrt(np.sum(z[..., Wsl] ** 2, -1))
        max_err = where_rows(was_ok, np.maximum(max_err, np.abs(omega_e)), max_err)
        sat_steps = sat_steps + np.where(was_ok & np.any(sat, -1), 1.0, 0.0)
        wd_peak = np.where(was_ok, np.maximum(wd_peak, wd), wd_peak)
        win = was_ok & (in_window > 0)
        gamma_sup = where_rows(win, np.maximum(gamma_sup, np.abs(ePb)), gamma_sup)
        gn = np.sqrt(np.sum(ePb**2, -1))
        gamma_norm_sup = np.where(win, np.maximum(gamma_norm_sup, gn), gamma_norm_sup)
        window_steps = window_steps + np.where(was_ok, in_window, 0.0)
        failure_time = np.where(was_ok & ~now_ok, t + dt, failure_time)

        z = where_rows(now_ok, z_new, z)
        status = np.where(was_ok, code, status).astype(np.int32)

    quad = z[..., _SL["quad"]]
    run = dict(max_err=max_err, sat_steps=sat_steps, status=status, failure_time=failure_time,
               window_steps=window_steps, gamma_sup=gamma_sup, gamma_norm_sup=gamma_norm_sup,
               dt=dt)  # fmt: skip
    W = z[..., Wsl].reshape(batch + (N_BASIS, 3))
    wn = np.sqrt(np.sum(z[..., Wsl] ** 2, -1))
    return dict(
        **loop_metrics(quad, run),
        weight_norm_peak=np.maximum(wd_peak, wn),
        weight_norm_final=wn,
        W=W,
    )


def simulate_single(config, model: PortModel, params: Any) -> dict[str, np.ndarray]:
    """One run (scalar params): a Python loop over steps on small NumPy arrays (``config``:
    the plant switch's common signature; the model holds its numbers)."""
    return _run(model, _as_batch(params, ()), ())


def simulate_vectorised(config, model: PortModel, params: Any) -> dict[str, np.ndarray]:
    """A batch (every param leaf of shape (B,)): the same step on a leading batch axis."""
    get = params._asdict() if hasattr(params, "_asdict") else dict(params)
    n = np.shape(np.asarray(get["gamma_q"]))
    if len(n) != 1:
        raise ValueError("simulate_vectorised wants params with one leading batch axis")
    return _run(model, _as_batch(params, n), n)
