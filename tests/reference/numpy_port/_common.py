"""What the port's two plants share: the status codes, the RK4 tableau, the refusal, the
Lyapunov P of Eq. (16) solved in NumPy and the frozen-row select."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_BASIS = 46  # sigma-pi basis beta_d
STATUS_DIVERGED = 1
STATUS_NONFINITE = 2

RK4_C = (0.0, 0.5, 0.5, 1.0)
RK4_W = tuple(np.array([1.0, 2.0, 2.0, 1.0]) / 6.0)


class UnsupportedConfig(ValueError):
    """The config (or a run parameter) uses something the NumPy port does not implement."""


def lyapunov_p(kp: np.ndarray, ki: np.ndarray) -> np.ndarray:
    """P of K^T P + P K = I, K = [[0, -I], [Ki, Kp]] (Eq. (16)), by the Kronecker form."""
    n = len(kp)
    eye, zero = np.eye(n), np.zeros((n, n))
    K = np.block([[zero, -eye], [np.diag(ki), np.diag(kp)]])
    m = 2 * n
    M = np.kron(np.eye(m), K.T) + np.kron(K.T, np.eye(m))
    P = np.linalg.solve(M, np.eye(m).reshape(-1, order="F")).reshape(m, m, order="F")
    return 0.5 * (P + P.T)


def where_rows(mask, a, b):
    """``a`` where the batch row's ``mask`` holds, else ``b`` (mask broadcast over a's tail)."""
    return np.where(np.reshape(mask, np.shape(mask) + (1,) * (a.ndim - np.ndim(mask))), a, b)


@dataclass(frozen=True)
class RunNumbers:
    """The numbers both plants' models carry: the controller's (gains, reference model, P b of
    (16), basis gain, actuators, the direct law on or off) and the run's (time, command, PE
    window, bounds)."""

    kp: np.ndarray
    ki: np.ndarray
    a: np.ndarray
    Pb: np.ndarray  # (6, 3)
    basis_gain: float
    position_limit: np.ndarray
    rate_limit: np.ndarray
    tau: float
    direct: bool

    hf_cutoff: float
    dt: float
    n_steps: int
    doublet_start: float
    doublet_half: float
    damage_onset: float
    pe_window: tuple[float, float]
    bound_rate: float
    bound_angle: float
    bound_speed_fraction: float
    bound_weight: float


def run_numbers(config) -> dict:
    """``RunNumbers``' fields from the config (keywords of a plant's model)."""
    f = lambda x: np.asarray(x, dtype=np.float64)  # noqa: E731
    kp, ki = f(config.kp), f(config.ki)
    b = np.concatenate([np.zeros((3, 3)), np.eye(3)])
    return dict(
        kp=kp,
        ki=ki,
        a=f(config.ref_a),
        Pb=lyapunov_p(kp, ki) @ b,
        basis_gain=float(config.direct_basis_gain),
        position_limit=f(config.position_limit),
        rate_limit=f(config.rate_limit),
        tau=float(config.actuator_tau_s),
        direct=bool(config.direct),
        hf_cutoff=float(config.hf_cutoff_factor * config.ref_a[1]),
        dt=float(config.dt),
        n_steps=int(config.n_steps),
        doublet_start=float(config.doublet_start_s),
        doublet_half=float(config.doublet_half_period_s),
        damage_onset=float(config.damage_onset_s),
        pe_window=tuple(float(v) for v in config.pe_window_s),
        bound_rate=float(config.bound_rate),
        bound_angle=float(config.bound_angle),
        bound_speed_fraction=float(config.bound_speed_fraction),
        bound_weight=float(config.bound_weight),
    )


def ratio(num, den):
    """num / den, 0 where den is 0."""
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def loop_metrics(quad, run) -> dict:
    """The metrics both plants report, from the quadratures ``quad`` = [ise p, q, r, hf_q,
    energy_e, hf_e, pe_beta, pe_theta] and the run's accumulators ``run`` (max_err, sat_steps,
    status, failure_time, window_steps, gamma_sup, gamma_norm_sup, dt)."""
    ise = quad[..., 0:3]
    hf_q, energy_e, hf_e, pe_beta, pe_theta = (quad[..., j] for j in range(3, 8))
    window = np.maximum(run["window_steps"] * run["dt"], run["dt"])
    return dict(
        ise=ise,
        max_abs_error=run["max_err"],
        hf_fraction=ratio(hf_q, ise[..., 1]),
        hf_fraction_elevator=ratio(hf_e, energy_e),
        saturated_time_s=run["sat_steps"] * run["dt"],
        status=run["status"],
        failure_time_s=run["failure_time"],
        pe_alpha0=np.repeat((pe_beta / window)[..., None], 3, -1),
        pe_alpha1=np.repeat((pe_theta / window)[..., None], 3, -1),
        pe_gamma=run["gamma_sup"],
        pe_gamma_norm=run["gamma_norm_sup"],
    )


def refusals(config, want: dict) -> list[str]:
    """What of the config differs from the keys the port implements, ``want``, in words."""
    return [f"{k} = {getattr(config, k)!r} (port: {v!r})" for k, v in want.items()
            if getattr(config, k) != v]  # fmt: skip
