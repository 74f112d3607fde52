"""The NumPy port's nonlinear GTM T2 plant and its loop (the GTM speed baseline; the port's switch,
``numpy_port``, picks it for ``plant = "gtm"``).

Same scheme as the engine (``hafc_jax/closed_loop``: ``_loop.vector_field``, ``_rk4``,
``_simulate.run``, ``_metrics``): the whole loop state (the 12-state rigid body, actuators,
reference model, PI integral, direct weights W, indirect weights Phi, the RLS covariance R,
high-pass filters, metric quadratures) is integrated by one classical RK4 step of ``dt``; the
controller's algebraic output is evaluated at every stage; the pilot command, the damage switch
and the PE window are sampled at the step start; a state that leaves the bounds (or turns
non-finite) is frozen with a status code and the time of the failure.

Written here in NumPy, from the package's documented equations and not from its code paths:
multilinear table lookup (searchsorted + a gather of the 2^d cell corners, extrapolating or
clipped per dimension, as NASA's lookup blocks), NASA's aero build-up (basic + mirrored ailerons
+ two rudder segments + four elevator segments + stabilizer + rate terms, the damaged path with
clipped rate tables, ``ddscale``/``ddinc`` and ``dC6_damage.bas``: the recipe of
hafc_jax/data/gtm_t2/README.md that tests/test_aircraft_aero.py's reference also follows), the
1976 atmosphere, the JetCat thrust polynomial with ram drag and the rotors' gyroscopic moment,
the 6-DOF rigid body, the sigma-pi basis, the paper's indirect basis and regressor, the revised
model (11)-(13), the guarded inversion (3), the direct law (15) with e-modification and the RLS
law (22)-(24) with the 1/m^2 normalisation. The Lyapunov P of Eq. (16) is solved here in NumPy.

Only numbers come from the package: the model data (the vendored tables, airframe, mass
properties of the damage cases, ``GTMModel``) and the trim and linearisation at the config's
condition (``hafc_jax.closed_loop.build``: initial state, trim surfaces and throttle, the
nominal rate-form model A1*, A2*, B*).

What the port implements (``port_model`` / ``check_supported`` refuse anything else, so the
speed ratio compares the same computation; tests/test_benchmark_gtm_port.py checks every metric
and the final weights against the engine):

- ``plant = "gtm"``, ``inversion_model = "nominal"``, ``indirect = "rls"`` with the paper's
  GTM basis (``indirect_basis = "auto"|"gtm"``), ``direct = true|false``;
- ``controller = "continuous"``, ``command = "doublet"``, ``actuator = "first_order"``,
  ``accel_estimate = "ideal"|"filter"``;
- batched ``gamma``, ``mu``, ``lam``, ``eta``, ``r`` (R(0) = r I) and ``doublet_amplitude``
  (``lam`` and ``eta`` are the Lyapunov law's: accepted, no effect, as in the engine); every other
  run parameter must be the config's (the trim is the config's condition); ``delay_s = 0``
  and ``gyro_noise_std = 0`` only (the engine evaluates its delay interpolation and draws the
  noise sample every step even then; the port skips that work, which favours NumPy);
- every metric of ``hafc_jax.closed_loop.Metrics`` (``indirect_error`` is nan with the GTM
  basis, as in the engine) and the final W and Phi. No decimated history (the engine records
  one; again NumPy's favour).

Two flavours of one implementation (every function takes arrays with any leading batch shape):
``simulate_single`` (one run: arrays of shape (3,), (46, 3), (21, 21), ...; a Python loop over
steps) and ``simulate_vectorised`` (the same step on a leading batch axis; a Python loop over
steps only).
"""

from __future__ import annotations

import itertools
import math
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

K_BASIS = 3  # the paper's GTM indirect basis: beta_omega = beta_delta = qn [1 a b], beta_x = qn
N_THETA = 3 * K_BASIS + 3 + 3 * K_BASIS  # 21

BARRIER_START = 0.5  # fraction of a divergence bound where the smooth barrier starts


# physics constants (hafc_jax/data/gtm_t2/README.md)
G = 32.17405  # ft/s^2, also lbf -> slug
T_SL, P_SL, R_AIR, LAPSE, EXPONENT = 518.67, 2116.22, 1716.559, 0.0035662, 5.2559
KNOT_FACTOR = 1.689 * 0.592487  # NASA's rate hats: p b / (2 * 1.689 * tas_kt), tas_kt = 0.592487 V
RPM_POLY = np.array([3.3035538475e-5, -8.354385314499e-3, 1.191126728328792, 31.518959847101669])
THRUST_CUBIC, THRUST_CONSTANT = 1.4847593013e-5, 0.412662356277121
H_PER_RPM_PCT = (math.pi * (0.75 / 12) ** 4 / 32) * (6.25 / 12) * 15.2 * (2 * math.pi / 60) * 1230
MIRROR = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
RUDDER_UPPER = np.array([0.5, 0.5, 0.5, 0.67, 0.67, 0.5])
RUDDER_LOWER = np.array([0.5, 0.5, 0.5, 0.33, 0.33, 0.5])
LATERAL_SIGN = np.array([False, True, False, True, False, True])  # CY, Cl, Cn
ELEVATOR_ARMS = np.array([-0.07, -0.03, 0.03, 0.07])  # LOB, LIB, RIB, ROB
LON, LAT = [0, 2, 4], [1, 3, 5]

# flat loop state: [plant 12 | surf 3 | omega_m 3 | integral 3 | W 138 | Phi 63 | R 441 |
#                   accel_z 3 | hp 2 | quad 8], plant = [u v w | p q r | phi theta psi | n e d]
# quad = [ise p, ise q, ise r, hf_q, energy_e, hf_e, pe_beta, pe_theta]
_SL: dict[str, slice] = {}
_o = 0
for _name, _n in (
    ("plant", 12),
    ("surf", 3),
    ("omega_m", 3),
    ("integral", 3),
    ("W", N_BASIS * 3),
    ("Phi", N_THETA * 3),
    ("R", N_THETA * N_THETA),
    ("accel_z", 3),
    ("hp", 2),
    ("quad", 8),
):
    _SL[_name] = slice(_o, _o + _n)
    _o += _n
N_STATE = _o

# run parameters that may vary over a batch (the rest must be the config's own)
PER_AXIS = ("gamma", "mu", "lam", "eta")  # (..., 3): one per axis (p, q, r)
BATCHED = (*(f"{k}_{a}" for k in PER_AXIS for a in "pqr"), "r", "doublet_amplitude")


# --- multilinear lookup ------------------------------------------------------------------


class Lookup:
    """A gridded table prepared for NumPy lookups: breakpoints, the data flattened to
    (cells, n_out) and the flat offsets of the 2^d cell corners."""

    def __init__(self, grids, data):
        self.grids = [np.asarray(g, dtype=np.float64) for g in grids]
        d = len(self.grids)
        data = np.asarray(data, dtype=np.float64)
        shape = data.shape[:d]
        self.out_shape = data.shape[d:]
        self.flat = np.ascontiguousarray(data.reshape(int(np.prod(shape)), -1))
        strides = [int(np.prod(shape[k + 1 :])) for k in range(d)]
        self.corners = np.array(list(itertools.product((0, 1), repeat=d)), dtype=bool)
        self.offsets = self.corners.astype(np.intp) @ np.asarray(strides, dtype=np.intp)
        self.strides = strides

    def __call__(self, points, clip=None):
        """Values at ``points`` (a list of d arrays of one shape S), shape S + out_shape.

        Per dimension: linear extrapolation from the end cell, or (``clip[k]``) the end value."""
        d = len(self.grids)
        clip = clip or (False,) * d
        base = 0
        weights = None
        for k, (grid, x) in enumerate(zip(self.grids, points, strict=True)):
            if clip[k]:
                x = np.clip(x, grid[0], grid[-1])
            i = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, grid.shape[0] - 2)
            lo = grid[i]
            t = (x - lo) / (grid[i + 1] - lo)
            t = np.asarray(t)[..., None]
            wk = np.where(self.corners[:, k], t, 1.0 - t)  # (..., 2^d)
            weights = wk if weights is None else weights * wk
            base = base + i * self.strides[k]
        values = self.flat[np.asarray(base)[..., None] + self.offsets]  # (..., 2^d, n_out)
        out = np.matmul(weights[..., None, :], values)[..., 0, :]
        return out.reshape(out.shape[:-1] + self.out_shape)


# --- the model's numbers -----------------------------------------------------------------


@dataclass(frozen=True)
class GTMPortModel(RunNumbers):
    """Every number of the closed loop on the GTM, host-side (NumPy float64)."""

    # aero tables (the damage tables already at the config's case)
    basic: Lookup
    aileron: Lookup
    rudder: Lookup
    elevator: Lookup
    rate_tables: tuple  # (roll, pitch, yaw) Lookups, outputs [CY Cl Cn] / [CX CZ Cm] / [CY Cl Cn]
    damage_basic: Lookup
    damage_scale: Lookup  # (3, 6) per alpha: ddscale of rates p, q, r
    damage_increment: Lookup  # (3, 6) per alpha: ddinc
    damaged: bool  # damage case > 0
    # airframe
    span: float
    chord: float
    area: float
    moment_reference: np.ndarray  # (3,)
    engine_position: np.ndarray  # (2, 3)
    thrust_lines: np.ndarray  # (2, 3)
    ram_drag: float
    # mass properties, nominal and of the damage case: weight lbf, cg (3,), inertia (3, 3), alive
    weight: tuple[float, float]
    cg: tuple[np.ndarray, np.ndarray]
    inertia: tuple[np.ndarray, np.ndarray]
    alive: tuple[np.ndarray, np.ndarray]  # (9,) each
    # the trim the run starts from, and the controller's model
    initial_plant: np.ndarray  # (12,)
    throttle_pct: np.ndarray  # (2,)
    speed_trim: float
    alpha_trim: float
    beta_trim: float
    surfaces_trim: np.ndarray
    A1s: np.ndarray
    A2s: np.ndarray
    Bs: np.ndarray
    rho_v2_trim: float
    V0: float  # the basis' speed scale (= the start trim's TAS)
    # controller
    floor: float
    accel_filter: bool
    accel_tau: float


def check_supported(config) -> None:
    bad = []
    want = dict(
        plant="gtm",
        inversion_model="nominal",
        controller="continuous",
        command="doublet",
        indirect="rls",
        actuator="first_order",
    )
    bad += refusals(config, want)
    if config.basis != "gtm":
        bad.append(f"indirect_basis = {config.indirect_basis!r} (port: the GTM basis)")
    if config.accel_estimate not in ("ideal", "filter"):
        bad.append(f"accel_estimate = {config.accel_estimate!r}")
    if config.delay_s != 0.0 or config.gyro_noise_std != 0.0:
        bad.append("delay_s / gyro_noise_std must be 0")
    if bad:
        raise UnsupportedConfig("NumPy GTM port does not implement: " + "; ".join(bad))


def port_model(config) -> GTMPortModel:
    """The numbers of ``config``: model data and the trim from the package (``build``)."""
    from hafc_jax.closed_loop import build

    check_supported(config)
    built = build(config)
    pp, model = built.plant_params, built.model
    f = lambda v: np.asarray(v, dtype=np.float64)  # noqa: E731
    gtm = pp.gtm
    aero, frame, mass = gtm.aero, gtm.airframe, gtm.mass
    k = int(config.damage_case)

    def lookup(table, case=None):
        data = f(table.data) if case is None else f(table.data)[case]
        return Lookup([f(g) for g in table.grids], data)

    angles = f(frame.engine_angles)
    t, s = angles[:, 1], angles[:, 2]
    lines = np.stack([np.cos(t) * np.cos(s), np.sin(s), -np.sin(t) * np.cos(s)], -1)
    st = pp.initial_state
    Bs = f(model.Bs)
    return GTMPortModel(
        basic=lookup(aero.basic),
        aileron=lookup(aero.aileron),
        rudder=lookup(aero.rudder),
        elevator=lookup(aero.elevator),
        rate_tables=(lookup(aero.roll_rate), lookup(aero.pitch_rate), lookup(aero.yaw_rate)),
        damage_basic=lookup(aero.damage_basic, k),
        damage_scale=lookup(aero.damage_rate_scale, k),
        damage_increment=lookup(aero.damage_rate_increment, k),
        damaged=k > 0,
        span=float(f(frame.span)),
        chord=float(f(frame.chord)),
        area=float(f(frame.wing_area)),
        moment_reference=f(frame.moment_reference),
        engine_position=f(frame.engine_position),
        thrust_lines=lines,
        ram_drag=float(f(frame.ram_drag_coef)),
        weight=(float(f(mass.weight)[0]), float(f(mass.weight)[k])),
        cg=(f(mass.cg)[0], f(mass.cg)[k]),
        inertia=(f(mass.inertia)[0], f(mass.inertia)[k]),
        alive=(f(mass.surfaces_alive)[0], f(mass.surfaces_alive)[k]),
        initial_plant=np.concatenate([f(st.uvw), f(st.pqr), f(st.euler), f(st.position)]),
        throttle_pct=f(pp.throttle_pct),
        speed_trim=float(f(pp.speed_trim)),
        alpha_trim=float(f(pp.alpha_trim)),
        beta_trim=float(f(pp.beta_trim)),
        surfaces_trim=f(model.surfaces_trim),
        A1s=f(model.A1s),
        A2s=f(model.A2s),
        Bs=Bs,
        rho_v2_trim=float(f(model.scales.rho_v2_trim)),
        V0=float(f(model.scales.speed_trim)),
        floor=float(config.inversion_floor * np.sqrt(np.sum(Bs**2))),
        accel_filter=config.accel_estimate == "filter",
        accel_tau=float(config.accel_filter_tau_s),
        **run_numbers(config),
    )


# --- small vector helpers (any leading shape) ----------------------------------------------


def _cross(u, v):
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0], -1)


def _kron(u, v):
    """kron of (..., n) and (..., m) vectors -> (..., n m)."""
    return (u[..., :, None] * v[..., None, :]).reshape(u.shape[:-1] + (u.shape[-1] * v.shape[-1],))


def _matvec(M, v):
    return np.matmul(M, v[..., None])[..., 0]


def _norm(x, axes):
    return np.sqrt(np.sum(x**2, axis=axes))


# --- the aircraft ------------------------------------------------------------------------


def air_data(s):
    """(V, alpha, beta, rho, qbar, pressure) of plant states s (..., 12), 1976 atmosphere."""
    u, v, w = s[..., 0], s[..., 1], s[..., 2]
    V = np.sqrt(u * u + v * v + w * w)
    temperature = T_SL - LAPSE * (-s[..., 11])
    pressure = P_SL * (temperature / T_SL) ** EXPONENT
    rho = pressure / (R_AIR * temperature)
    return V, np.arctan2(w, u), np.arcsin(v / V), rho, 0.5 * rho * V * V, pressure


def aero_coefficients(m: GTMPortModel, alpha, beta, hats, surfaces, on: float):
    """C6 (..., 6) = [CX CY CZ Cl Cm Cn] about the moment reference (angles rad, hats (..., 3),
    surfaces (..., 3) rad [aileron, elevator, rudder]), damage switched on by ``on``."""
    a, b = np.rad2deg(alpha), np.rad2deg(beta)
    deg = np.rad2deg(surfaces)
    d_ail, d_ele, d_rud = deg[..., 0], deg[..., 1], deg[..., 2]
    alive = m.alive[0] + on * (m.alive[1] - m.alive[0])

    c6 = m.basic([a, b])
    # right aileron at (beta, d); the left one by mirror symmetry at (-beta, -d)
    c6 = c6 + (alive[1] * m.aileron([a, b, d_ail]) + alive[0] * MIRROR * m.aileron([a, -b, -d_ail]))
    # the rudder table holds negative deflections: a positive one is the mirror image
    sgn = np.where(d_rud >= 0.0, -1.0, 1.0)
    rud = m.rudder([a, sgn * b, sgn * d_rud]) * np.where(LATERAL_SIGN, sgn[..., None], 1.0)
    c6 = c6 + (alive[2] * RUDDER_UPPER + alive[3] * RUDDER_LOWER) * rud
    # four elevator segments (each a quarter of the table's increment) and the stabilizer
    zero = np.zeros_like(a)
    e_d = m.elevator([a, b, zero, d_ele])
    e_0 = m.elevator([a, b, zero, zero])
    de = e_d - e_0
    seg = alive[4:8]
    long_factor = 0.25 * np.sum(seg)
    arm = 0.25 * np.sum(seg * ELEVATOR_ARMS)
    el = np.zeros(c6.shape)
    el[..., LON] = long_factor * de + alive[8] * e_0
    el[..., 3] += arm * de[..., 1]
    el[..., 5] += -arm * de[..., 0]
    c6 = c6 + el
    # rate terms: undamaged tables extrapolate; the damaged path clips them, scales each rate's
    # six-vector by ddscale and adds the side-force increments ddinc
    undamaged = np.zeros(c6.shape)
    damaged = np.zeros(c6.shape)
    scale = m.damage_scale([a], (True,))  # (..., 3, 6)
    for j, (table, idx) in enumerate(zip(m.rate_tables, (LAT, LON, LAT), strict=True)):
        hat = hats[..., j]
        undamaged[..., idx] += table([a, hat])
        clipped = np.zeros(c6.shape)
        clipped[..., idx] = table([a, hat], (True, True))
        damaged = damaged + scale[..., j, :] * clipped
    increment = m.damage_increment([a])  # (..., 3, 6)
    damaged[..., 1] += np.sum(increment[..., :, 1] * hats, -1)
    rate_on = on * float(m.damaged)
    c6 = c6 + undamaged + rate_on * (damaged - undamaged)
    return c6 + on * m.damage_basic([a, b], (True, True))


def plant_derivative(m: GTMPortModel, s, surfaces, on: float):
    """d s / dt (..., 12) of the nonlinear GTM at actual surfaces (..., 3) rad."""
    uvw, pqr, euler = s[..., 0:3], s[..., 3:6], s[..., 6:9]
    V, alpha, beta, _, qbar, pressure = air_data(s)
    weight = m.weight[0] + on * (m.weight[1] - m.weight[0])
    cg = m.cg[0] + on * (m.cg[1] - m.cg[0])
    inertia = m.inertia[0] + on * (m.inertia[1] - m.inertia[0])
    lengths = np.array([m.span, m.chord, m.span])
    hats = pqr * lengths / (2.0 * KNOT_FACTOR * V)[..., None]
    c6 = aero_coefficients(m, alpha, beta, hats, surfaces, on)
    qs = (qbar * m.area)[..., None]
    force = qs * c6[..., :3]
    moment = qs * lengths * c6[..., 3:] + _cross(m.moment_reference - cg, force)
    # engines: thrust polynomial with ram drag along each thrust line, gyroscopic omega x H
    rpm = np.polyval(RPM_POLY, m.throttle_pct)  # (2,)
    gross = (pressure / P_SL)[..., None] * (THRUST_CUBIC * rpm**3 + THRUST_CONSTANT)
    thrust = np.maximum(0.0, gross - m.ram_drag * (qbar * m.area)[..., None])  # (..., 2)
    fe = thrust[..., :, None] * m.thrust_lines  # (..., 2, 3)
    me = _cross(m.engine_position - cg, fe)
    H = (H_PER_RPM_PCT * rpm) @ m.thrust_lines
    force = force + fe.sum(-2)
    moment = moment + me.sum(-2) + _cross(pqr, H)
    # rigid body, flat earth, 3-2-1 Euler angles
    phi, theta, psi = euler[..., 0], euler[..., 1], euler[..., 2]
    sf, cf, st, ct, sp, cp = (
        np.sin(phi),
        np.cos(phi),
        np.sin(theta),
        np.cos(theta),
        np.sin(psi),
        np.cos(psi),
    )
    gravity = G * np.stack([-st, sf * ct, cf * ct], -1)
    uvw_dot = force / (weight / G) + gravity - _cross(pqr, uvw)
    rhs = moment - _cross(pqr, _matvec(inertia, pqr))
    pqr_dot = np.linalg.solve(inertia, rhs[..., None])[..., 0]
    p, q, r = pqr[..., 0], pqr[..., 1], pqr[..., 2]
    euler_dot = np.stack(
        [p + np.tan(theta) * (q * sf + r * cf), q * cf - r * sf, (q * sf + r * cf) / ct], -1
    )
    u, v, w = uvw[..., 0], uvw[..., 1], uvw[..., 2]
    ned = np.stack(
        [
            ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w,
            ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w,
            -st * u + sf * ct * v + cf * ct * w,
        ],
        -1,
    )
    return np.concatenate([uvw_dot, pqr_dot, euler_dot, ned], -1)


def sense(m: GTMPortModel, s):
    """(omega, x = [V - V0, alpha - alpha0, beta - beta0], V, alpha, beta, rho)."""
    V, alpha, beta, rho, _, _ = air_data(s)
    x = np.stack([V - m.speed_trim, alpha - m.alpha_trim, beta - m.beta_trim], -1)
    return s[..., 3:6], x, V, alpha, beta, rho


# --- the closed loop -----------------------------------------------------------------------


def vector_field(m: GTMPortModel, z, command, on: float, in_window: float, p):
    """dz/dt (..., N_STATE) and the first-stage signals (omega, x, omega_e, u_cmd, sat, ePb)."""
    batch = z.shape[:-1]
    s = z[..., _SL["plant"]]
    surf = z[..., _SL["surf"]]
    omega_m = z[..., _SL["omega_m"]]
    integral = z[..., _SL["integral"]]
    W = z[..., _SL["W"]].reshape(batch + (N_BASIS, 3))
    Phi = z[..., _SL["Phi"]].reshape(batch + (N_THETA, 3))
    R = z[..., _SL["R"]].reshape(batch + (N_THETA, N_THETA))
    hp = z[..., _SL["hp"]]

    omega, x, V, alpha, beta, rho = sense(m, s)
    uvw = s[..., 0:3]
    theta, phi = s[..., 7], s[..., 6]
    throttle = np.mean(m.throttle_pct) / 100.0

    # reference model (5), error, PI (6)
    d_omega_m = -m.a * (omega_m - command)
    omega_e = omega_m - omega
    ePb = integral @ m.Pb[:3] + omega_e @ m.Pb[3:]
    u_e = m.kp * omega_e + m.ki * integral

    # sigma-pi basis beta_d (C1..C6; C3 from the actual surfaces)
    qn = rho * V**2 / m.rho_v2_trim
    one = np.ones(batch)
    one_ab = np.stack([one, alpha, beta], -1)
    beta_d = m.basis_gain * np.concatenate(
        [
            qn[..., None] * np.stack([one, alpha, beta, alpha**2, beta**2, alpha * beta], -1),
            qn[..., None] * _kron(omega, one_ab),
            qn[..., None] * _kron(surf, one_ab),
            _kron(omega, omega),
            _kron(omega, uvw / m.V0),
            np.stack([one, theta, phi, np.full(batch, throttle)], -1),
        ],
        -1,
    )

    # the paper's indirect basis and the revised model (11)-(13): Phi^T Theta = dA1 w + dA2 x + dB d
    bw = qn[..., None] * one_ab  # (..., 3) = beta_omega = beta_delta
    x_scale = np.array([m.V0, 1.0, 1.0])
    pw = Phi[..., 0:9, :].reshape(batch + (3, K_BASIS, 3))  # [j, l, i]
    px = Phi[..., 9:12, :]  # [j, i] (k_x = 1)
    pd = Phi[..., 12:21, :].reshape(batch + (3, K_BASIS, 3))
    dA1 = np.einsum("...jli,...l->...ij", pw, bw)
    dA2 = np.swapaxes(px, -1, -2) * qn[..., None, None] / x_scale
    dB = np.einsum("...jli,...l->...ij", pd, bw)
    A1h, A2h, Bh = m.A1s + dA1, m.A2s + dA2, m.Bs + dB

    # inversion (3) with the guarded inverse (B^T B + floor^2 I)^-1 B^T
    u_d = np.matmul(beta_d[..., None, :], W)[..., 0, :] if m.direct else np.zeros_like(omega)
    omega_dot_d = d_omega_m + u_e - u_d
    rhs = omega_dot_d - _matvec(A1h, omega) - _matvec(A2h, x)
    BhT = np.swapaxes(Bh, -1, -2)
    M = BhT @ Bh + m.floor**2 * np.eye(3)
    u_cmd = m.surfaces_trim + np.linalg.solve(M, _matvec(BhT, rhs)[..., None])[..., 0]

    # first-order actuators (delay 0: the delayed command is the command) and the plant
    lim = m.position_limit
    sat = (u_cmd < -lim) | (u_cmd > lim)
    d_surf = np.clip((np.clip(u_cmd, -lim, lim) - surf) / m.tau, -m.rate_limit, m.rate_limit)
    applied = surf
    d_plant = plant_derivative(m, s, applied, on)
    d_integral = np.where(sat, 0.0, omega_e)
    surf_dev = applied - m.surfaces_trim

    # direct law (15) with e-modification
    if m.direct:
        norm = _norm(ePb, -1)
        g = p["gamma"][..., None, :]  # (..., 1, 3): each axis' column its own rate
        mun = (p["mu"] * norm[..., None])[..., None, :]
        dW = -g * (beta_d[..., :, None] * ePb[..., None, :] + mun * W)
    else:
        dW = np.zeros(W.shape)

    # RLS (22)-(24): regressor Theta, eps_hat against the nominal model, 1/m^2 normalisation
    Theta = np.concatenate(
        [_kron(omega, bw), (x / x_scale) * qn[..., None], _kron(surf_dev, bw)], -1
    )
    if m.accel_filter:
        omega_dot_hat = (omega - z[..., _SL["accel_z"]]) / m.accel_tau
        d_accel = omega_dot_hat
    else:
        omega_dot_hat = d_plant[..., 3:6]
        d_accel = np.zeros_like(omega)
    eps = omega_dot_hat - _matvec(m.A1s, omega) - _matvec(m.A2s, x) - _matvec(m.Bs, surf_dev)
    RT = _matvec(R, Theta)
    m2 = 1.0 + np.sum(Theta * RT, -1)
    err = np.matmul(Theta[..., None, :], Phi)[..., 0, :] - eps
    dPhi = -(RT[..., :, None] * err[..., None, :]) / m2[..., None, None]
    # the engine symmetrises dR = 0.5 (dR + dR^T); RT_i RT_j / m2 is already symmetric to the
    # bit (IEEE products commute), so the port leaves that pass out (NumPy's favour)
    dR = -(RT[..., :, None] * RT[..., None, :]) / m2[..., None, None]

    # metric filters and quadratures
    elev_dev = applied[..., 1] - m.surfaces_trim[1]
    y_q = omega_e[..., 1] - hp[..., 0]
    y_e = elev_dev - hp[..., 1]
    d_hp = m.hf_cutoff * np.stack([y_q, y_e], -1)
    d_quad = np.concatenate(
        [
            omega_e**2,
            np.stack(
                [
                    y_q**2,
                    elev_dev**2,
                    y_e**2,
                    in_window * np.sum(beta_d**2, -1),
                    in_window * np.sum(Theta**2, -1),
                ],
                -1,
            ),
        ],
        -1,
    )
    flat = lambda a, n: a.reshape(batch + (n,))  # noqa: E731
    dz = np.concatenate(
        [
            d_plant,
            d_surf,
            d_omega_m,
            d_integral,
            flat(dW, N_BASIS * 3),
            flat(dPhi, N_THETA * 3),
            flat(dR, N_THETA * N_THETA),
            d_accel,
            d_hp,
            d_quad,
        ],
        -1,
    )
    return dz, (omega, x, omega_e, u_cmd, sat, ePb)


def _as_batch(config, params: Any, batch_shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    """RunParams (or a mapping) -> the batched leaves as float arrays of ``batch_shape``; every
    other leaf must equal the config's value (refused otherwise)."""
    get = params._asdict() if hasattr(params, "_asdict") else dict(params)
    out = {}
    for k in BATCHED:
        out[k] = np.broadcast_to(np.asarray(get[k], dtype=np.float64), batch_shape)
    bad = []
    for k, v in get.items():
        if k in BATCHED:
            continue
        want = config.run_value(k)
        if not np.all(np.asarray(v, dtype=np.float64) == np.float64(want)):
            bad.append(k)
    if bad:
        raise UnsupportedConfig(
            "NumPy GTM port: only " + ", ".join(BATCHED) + " may differ from the config; "
            "these do: " + ", ".join(bad)
        )
    for k in PER_AXIS:
        out[k] = np.stack([out.pop(f"{k}_{a}") for a in "pqr"], -1)
    return out


def initial_state(m: GTMPortModel, p: dict[str, np.ndarray], batch: tuple[int, ...]):
    """The loop at t = 0: the plant at its trim, every controller state zero, R(0) = r I."""
    z = np.zeros(batch + (N_STATE,))
    z[..., _SL["plant"]] = m.initial_plant
    z[..., _SL["surf"]] = m.surfaces_trim
    eye = np.eye(N_THETA).reshape(-1)
    z[..., _SL["R"]] = p["r"][..., None] * eye
    return z


def _run(
    m: GTMPortModel, p: dict[str, np.ndarray], batch: tuple[int, ...]
) -> dict[str, np.ndarray]:
    dt = m.dt
    z = initial_state(m, p, batch)
    status = np.zeros(batch, dtype=np.int32)
    max_err = np.zeros(batch + (3,))
    sat_steps = np.zeros(batch)
    wd_peak = np.zeros(batch)
    phi_peak = np.zeros(batch)
    gamma_sup = np.zeros(batch + (3,))
    gamma_norm_sup = np.zeros(batch)
    window_steps = np.zeros(batch)
    failure_time = np.full(batch, np.inf)
    usage_peak = np.zeros(batch)
    barrier = np.zeros(batch)
    excursion = np.zeros(batch + (2,))  # |alpha - alpha0|, |beta - beta0| peaks
    w0, w1 = m.pe_window
    Wsl, Psl = _SL["W"], _SL["Phi"]

    for i in range(m.n_steps):
        t = i * dt
        up = (t >= m.doublet_start) & (t < m.doublet_start + m.doublet_half)
        down = (t >= m.doublet_start + m.doublet_half) & (
            t < m.doublet_start + 2.0 * m.doublet_half
        )
        q_cmd = p["doublet_amplitude"] * (float(up) - float(down))
        command = np.stack([0.0 * q_cmd, q_cmd, 0.0 * q_cmd], -1)
        on = float(t >= m.damage_onset)
        in_window = float((t >= w0) & (t < w1))

        k = np.zeros_like(z)
        incr = np.zeros_like(z)
        s1 = None
        for c, w in zip(RK4_C, RK4_W, strict=True):
            k, sig = vector_field(m, z + (c * dt) * k, command, on, in_window, p)
            if s1 is None:
                s1 = sig
            incr = incr + w * k
        z_new = z + dt * incr
        omega1, x1, omega_e, u_cmd, sat, ePb = s1

        omega_n, x_n, *_ = sense(m, z_new[..., _SL["plant"]])
        finite = np.all(np.isfinite(z_new), -1) & np.all(np.isfinite(u_cmd), -1)
        inside = np.all(np.abs(omega_n) <= m.bound_rate, -1)
        inside &= np.all(np.abs(x_n[..., 1:]) <= m.bound_angle, -1)
        inside &= np.abs(x_n[..., 0]) <= m.bound_speed_fraction * m.V0
        inside &= _norm(z_new[..., Wsl], -1) <= m.bound_weight
        inside &= _norm(z_new[..., Psl], -1) <= m.bound_weight
        code = np.where(finite, np.where(inside, 0, STATUS_DIVERGED), STATUS_NONFINITE)
        was_ok = status == 0
        now_ok = was_ok & (code == 0)

        # accumulators from the state and first-stage signals at t_k
        wd = _norm(z[..., Wsl], -1)
        ph = _norm(z[..., Psl], -1)
        usage = np.max(
            np.concatenate(
                [
                    np.abs(omega1) / m.bound_rate,
                    np.abs(x1[..., 1:]) / m.bound_angle,
                    np.stack(
                        [
                            np.abs(x1[..., 0]) / (m.bound_speed_fraction * m.V0),
                            wd / m.bound_weight,
                            ph / m.bound_weight,
                        ],
                        -1,
                    ),
                ],
                -1,
            ),
            -1,
        )
        max_err = where_rows(was_ok, np.maximum(max_err, np.abs(omega_e)), max_err)
        sat_steps = sat_steps + np.where(was_ok & np.any(sat, -1), 1.0, 0.0)
        wd_peak = np.where(was_ok, np.maximum(wd_peak, wd), wd_peak)
        phi_peak = np.where(was_ok, np.maximum(phi_peak, ph), phi_peak)
        win = was_ok & (in_window > 0)
        gamma_sup = where_rows(win, np.maximum(gamma_sup, np.abs(ePb)), gamma_sup)
        gn = _norm(ePb, -1)
        gamma_norm_sup = np.where(win, np.maximum(gamma_norm_sup, gn), gamma_norm_sup)
        window_steps = window_steps + np.where(was_ok, in_window, 0.0)
        failure_time = np.where(was_ok & ~now_ok, t + dt, failure_time)
        usage_peak = np.where(was_ok, np.maximum(usage_peak, usage), usage_peak)
        barrier = barrier + np.where(was_ok, dt * np.maximum(usage - BARRIER_START, 0.0) ** 2, 0.0)
        excursion = where_rows(was_ok, np.maximum(excursion, np.abs(x1[..., 1:])), excursion)

        z = where_rows(now_ok, z_new, z)
        status = np.where(was_ok, code, status).astype(np.int32)

    quad = z[..., _SL["quad"]]
    run = dict(max_err=max_err, sat_steps=sat_steps, status=status, failure_time=failure_time,
               window_steps=window_steps, gamma_sup=gamma_sup, gamma_norm_sup=gamma_norm_sup,
               dt=dt)  # fmt: skip
    wn = _norm(z[..., Wsl], -1)
    pn = _norm(z[..., Psl], -1)
    return dict(
        **loop_metrics(quad, run),
        weight_norm_peak=np.maximum(wd_peak, wn),
        weight_norm_final=wn,
        weight_norm_peak_indirect=np.maximum(phi_peak, pn),
        weight_norm_final_indirect=pn,
        indirect_error=np.full(batch, np.nan),  # the GTM basis has no known truth
        bound_usage_peak=usage_peak,
        bound_barrier=barrier,
        elevator_energy=quad[..., 4],  # energy_e
        alpha_excursion_peak=excursion[..., 0],
        beta_excursion_peak=excursion[..., 1],
        W=z[..., Wsl].reshape(batch + (N_BASIS, 3)),
        Phi=z[..., Psl].reshape(batch + (N_THETA, 3)),
    )


def simulate_single(config, model: GTMPortModel, params: Any) -> dict[str, np.ndarray]:
    """One run (scalar params): a Python loop over steps on small NumPy arrays."""
    return _run(model, _as_batch(config, params, ()), ())


def simulate_vectorised(config, model: GTMPortModel, params: Any) -> dict[str, np.ndarray]:
    """A batch (every param leaf of shape (B,)): the same step on a leading batch axis."""
    get = params._asdict() if hasattr(params, "_asdict") else dict(params)
    n = np.shape(np.asarray(get["gamma_q"]))
    if len(n) != 1:
        raise ValueError("simulate_vectorised wants params with one leading batch axis")
    return _run(model, _as_batch(config, params, n), n)
