"""The linearised closed loop of a run (analysis/aircraft_loop.py) and its MIMO margins
(analysis/mimo_margins.py), against independent references (issue 20):

- central differences of the engine's own nonlinear closed-loop vector field
  (``closed_loop._loop.vector_field``) at the trim, on the damaged GTM;
- python-control's ``feedback`` of the plant and controller as exported state-space systems;
- python-control's ``stability_margins`` (loop at a time: the other channels closed by
  state-space algebra, not by ``1/S_ii - 1``) and ``disk_margins`` (loop at a time), on 112
  configurations: damage cases 0-6 x 16 random gains, couplings and actuator lags;
- the simultaneous disk margin's mu (a D-scaled upper bound) against the lower bound
  ``max_U rho(U M)`` over diagonal unitary U, which equals mu for complex scalar blocks
  (python-control needs slycot for MIMO disk margins; with slycot installed its own
  ``stability_margins`` changes, so the reference is made here instead);
- the common delay margin against Pade-delayed closed loops from python-control just inside
  and outside it.
"""

from __future__ import annotations

import functools

import control as ct
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hafc_jax.aircraft.linearize import air_rates
from hafc_jax.aircraft.state import GTMState, body_velocity
from hafc_jax.analysis import aircraft_loop as al
from hafc_jax.analysis import mimo_margins as mm
from hafc_jax.analysis.lyapunov import pi_lyapunov
from hafc_jax.closed_loop import _controller as controller
from hafc_jax.closed_loop import default_params, make_config
from hafc_jax.closed_loop._loop import StepContext, initial_state, vector_field
from hafc_jax.closed_loop._simulate import inputs, plant_of, resolve
from hafc_jax.closed_loop._structure import structure

CASES = range(7)
EAS_KT = 100.0


def _config(case, **kw):
    return make_config({"plant": "gtm", "damage_case": case, "eas_kt": EAS_KT,
                        "duration_s": 1.0, **kw})  # fmt: skip


@functools.cache
def _numbers(case):
    cfg = _config(case)
    rp = default_params(cfg)
    _, _, cn = inputs(cfg, rp)
    return cfg, rp, cn


def _parts(case, kp, ki, g, c, tau, delay=0.0):
    cfg, rp, cn = _numbers(case)
    p = resolve(cfg, rp)
    floor = float(p.gains.inversion_floor) * float(np.linalg.norm(np.asarray(p.model.Bs)))
    ctrl = al.controller_part(p.model.A1s, p.model.A2s, p.model.Bs, floor, kp, ki, g, c)
    return al.loop_parts(cn.A_damaged, cn.B_damaged, ctrl, tau_s=tau, delay_s=delay)


def test_pb_closed_form_matches_the_lyapunov_solve():
    kp, ki = np.array([1.5, 3.0, 12.0]), np.array([0.7, 4.0, 36.0])
    p12, p22 = al.pi_pb(kp, ki)
    ref = pi_lyapunov(jnp.asarray(kp), jnp.asarray(ki))
    np.testing.assert_allclose(p12, np.asarray(ref.p12), rtol=1e-14)
    np.testing.assert_allclose(p22, np.asarray(ref.p22), rtol=1e-14)


def _reduced_field(case):
    """z = [s (8), delta (3), xi (3)] -> its derivative through the engine's vector field, with
    no adaptive law, the command at zero and no delay (the trim is z = 0)."""
    cfg = _config(case, actuator="first_order", doublet_amplitude=0.0)
    assert not cfg.law_names
    s = structure(cfg)
    rp = default_params(cfg)
    params = resolve(cfg, rp)
    plant = plant_of(s)
    c = controller.constants(params, s)
    z0 = initial_state(s, plant, params)
    st0 = z0.plant
    pp = params.plant
    s0 = jnp.concatenate([jnp.stack([pp.speed_trim, pp.alpha_trim, pp.beta_trim]), st0.pqr,
                          st0.euler[:2]])  # fmt: skip
    ctx = StepContext(
        t_step=jnp.asarray(0.0), command=jnp.zeros(3), damage_on=jnp.asarray(1.0),
        noise=jnp.zeros(3), buffer=jnp.zeros((s.delay_buffer_len, 3)), u_step=jnp.zeros(3),
        in_window=jnp.asarray(0.0), gust_noise=jnp.zeros(0),
    )  # fmt: skip

    def field(z):
        sv = s0 + z[:8]
        V, alpha, beta = sv[0], sv[1], sv[2]
        uvw = body_velocity(V, alpha, beta)
        state = GTMState(uvw=uvw, pqr=sv[3:6], euler=jnp.stack([sv[6], sv[7], st0.euler[2]]),
                         position=st0.position)  # fmt: skip
        zz = z0._replace(plant=state, surfaces=z0.surfaces + z[8:11], integral=z[11:14])
        dz, _ = vector_field(s, plant, params, c, zz, jnp.asarray(0.0), ctx, jnp.asarray(True))
        d8 = jnp.concatenate([air_rates(V, uvw, dz.plant.uvw), dz.plant.pqr, dz.plant.euler[:2]])
        return jnp.concatenate([d8, dz.surfaces, dz.integral])

    return jax.jit(field), params


@pytest.mark.parametrize("case", [0, 4])
def test_linearisation_matches_finite_differences_of_the_nonlinear_loop(case):
    field, params = _reduced_field(case)
    z = jnp.zeros(14)
    f0 = np.asarray(field(z))
    assert np.max(np.abs(f0)) < 1e-8  # the trim is an equilibrium of the closed loop
    scale = np.array([1.0] + [1e-3] * 13)  # V in ft/s, the rest in rad or rad/s
    J = np.empty((14, 14))
    for k in range(14):
        h = 1e-5 * scale[k]
        e = np.zeros(14)
        e[k] = h
        J[:, k] = (np.asarray(field(z + e)) - np.asarray(field(z - e))) / (2 * h)
    parts = _parts(case, params.gains.kp, params.gains.ki, 0.0, 0.0,
                   float(params.actuation.tau_s))  # fmt: skip
    A = al.closed_loop_matrix(parts)[:14, :14]  # the w states (no law here) left out
    err = np.max(np.abs(J - A)) / np.max(np.abs(A))
    assert err < 1e-6, err


def _random_configs(n_per_case=16, seed=7):
    rng = np.random.default_rng(seed)
    rows = []
    for case in CASES:
        for _ in range(n_per_case):
            kp = rng.uniform(1.0, 6.0, 3)
            ki = kp**2 / 4 * rng.uniform(0.3, 1.5, 3)
            g = 10 ** rng.uniform(-1, 2.5, 3) * (rng.random() < 0.85)
            c = rng.uniform(0.0, 5.0, 3)
            tau = rng.choice([0.0, 0.025, 0.05])
            rows.append((case, kp, ki, g, c, tau))
    return rows


CONFIGS = _random_configs()


@pytest.fixture(scope="module")
def batches():
    """The 112 configurations as batches of equal size (with or without actuator states)."""
    out = {}
    for tau_kind in (False, True):
        sel = [r for r in CONFIGS if (r[5] > 0) == tau_kind]
        parts = [_parts(*r) for r in sel]
        stacked = al.LoopParts(*(np.stack(leaves) for leaves in zip(*parts, strict=True)))
        out[tau_kind] = (sel, stacked)
    return out


def _ss_loop(stacked, row, where="inputs"):
    A, B, C, D = al.broken_state_space(al.LoopParts(*(x[row] for x in stacked)), where)
    return A, B, C, D


def test_closed_loop_equals_python_control_feedback(batches):
    for sel, stacked in batches.values():
        for row in range(0, len(sel), 5):
            p = al.LoopParts(*(x[row] for x in stacked))
            P = ct.ss(p.Ap, p.Bp, p.Cp, np.zeros((6, 3)))
            K = ct.ss(p.Ac, p.Bc, p.Cc, p.Dc)
            cl = ct.feedback(P, K, sign=+1)  # u = K y, the controller's own sign
            np.testing.assert_allclose(al.closed_loop_matrix(p), cl.A, rtol=0, atol=1e-12)


def _channel_ss(A, B, C, i):
    """Channel i's SISO loop with the others closed, by state-space algebra (L = C (sI-A)^-1 B
    of the broken loop; closing channel j means u_j = -L_j-output, i.e. A - B_o C_o)."""
    o = [j for j in range(3) if j != i]
    return ct.ss(A - B[:, o] @ C[o, :], B[:, [i]], C[[i], :], 0)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    if np.isinf(a) and np.isinf(b):
        return 0.0 if a == b else np.inf
    return np.abs(a - b) / max(np.abs(b), 1e-300)


W_LOW = 1e-5  # rad/s


def _reference(sys):
    """python-control's (GM, PM, DM) from all its crossovers (``returnall``), selected by its
    own rules (GM: smallest |log GM|; PM: smallest |PM|; DM: MATLAB's min over gain
    crossovers). These loops have poles at s = 0 that cancel exactly (attitude states that no
    loop reads), where its polynomial form evaluates 0/0: it then reports crossovers at
    1e-13-1e-7 rad/s: gain crossovers that its own frequency response does not have (|L| there
    is not 1), and phase crossovers near w = 0 with a 0/0 gain, or none where L(0) is finite
    and negative. So crossovers below W_LOW are dropped, and the one at w = 0 (python-control's
    rule: L(0) finite and on the negative real axis) is read from its frequency response at
    1e-7 rad/s where that is finite (|L| < 1e8) and real (|Im| <= 1e-3 |Re|). A channel
    without gain (a surface a damage case removes) comes back from its transfer-function round
    trip with ~1e-14 terms and phase crossovers at GM ~ 1e13: those above 1e9 (``L_ZERO``, the
    rule of the code under test too) are no crossover."""
    gms, pms, _, wpcs, wgcs, _ = (np.atleast_1d(x).astype(float)
                                  for x in ct.stability_margins(sys, returnall=True))  # fmt: skip
    low = wpcs < W_LOW
    gms = gms[~low & (gms < 1 / mm.L_ZERO)]  # |L| < 1e-9 there: rounding of a zero gain
    l0 = complex(sys(1e-7j))  # L(0), where it is finite and on the negative real axis
    if abs(l0) < 1e8 and l0.real < 0 and abs(l0.imag) <= 1e-3 * abs(l0.real):
        gms = np.append(gms, 1.0 / abs(l0.real))
    gm = gms[np.argmin(np.maximum(gms, 1.0 / gms))] if gms.size else np.inf
    keep = wgcs >= W_LOW
    pms, wgcs = pms[keep], wgcs[keep]
    pm = pms[np.argmin(np.abs(pms))] if pms.size else np.inf
    dm = np.min(np.mod(pms, 360) * np.pi / 180 / wgcs) if wgcs.size else np.inf
    return gm, pm, dm


@pytest.mark.parametrize("where", ["inputs", "rates"])
def test_loop_at_a_time_margins_match_python_control(batches, where):
    n_checked = 0
    for sel, stacked in batches.values():

        def resp(rows, w, stacked=stacked):
            return al.loop_response(al.LoopParts(*(x[rows] for x in stacked)), w, where)

        lm = mm.loop_at_a_time(resp, len(sel), 3)
        for row in range(len(sel)):
            A, B, C, _ = _ss_loop(stacked, row, where)
            for i in range(3):
                sys = _channel_ss(A, B, C, i)
                gm, pm, dm = _reference(sys)
                got = (lm.gain_margin, lm.phase_margin_deg, lm.delay_margin_s)
                for name, a, b in zip(("GM", "PM", "DM"), got, (gm, pm, dm), strict=True):
                    a = a[row, i]
                    assert _rel(a, b) < 1e-6, (where, row, i, name, a, b)
                n_checked += 1
    assert n_checked >= 300


def test_loop_at_a_time_disk_margins_match_python_control(batches):
    w = np.logspace(-2, 2.5, 181)
    n = 0
    for sel, stacked in batches.values():
        one, _ = mm.disk_margins(al.loop_response(stacked, w), w, simultaneous=False)
        for row in range(len(sel)):
            A, B, C, _ = _ss_loop(stacked, row)
            for i in range(3):
                dmi, dgm, dpm = ct.disk_margins(_channel_ss(A, B, C, i), w)
                assert abs(one.margin[row, i] - dmi) <= 1e-6 * dmi, (row, i)
                if dmi > 2 - 1e-9:  # a channel without gain: S = 1, alpha = 2, where the disk
                    # gain margin (1 + a/2)/(1 - a/2) is singular: rounding decides inf or not
                    assert one.gain_margin_db[row, i] > 200 and dgm > 200, (row, i)
                    continue
                assert _rel(one.gain_margin_db[row, i], dgm) < 1e-6, (row, i)
                assert _rel(one.phase_margin_deg[row, i], dpm) < 1e-6, (row, i)
            n += 1
    assert n == len(CONFIGS) >= 100


def _rho(M, th):
    """Spectral radius of ``diag(e^{j t1}, e^{j t2}, 1) M``: M (n, 3, 3), th (n, k, 2) -> (n, k)."""
    u = np.exp(1j * np.concatenate([th, np.zeros((*th.shape[:-1], 1))], -1))
    return np.max(np.abs(np.linalg.eigvals(u[..., :, None] * M[:, None])), -1)


def _rho_grid(M, n_phase, top=1):
    """``max`` of ``_rho`` over an n_phase x n_phase grid of the phases, and the ``top`` best
    grid points (n, top, 2)."""
    ph = np.linspace(-np.pi, np.pi, n_phase + 1)[:-1]
    t = np.stack(np.meshgrid(ph, ph, indexing="ij"), -1).reshape(-1, 2)
    vals = np.concatenate([_rho(M[i : i + 64], np.broadcast_to(t, (len(M[i : i + 64]), *t.shape)))
                           for i in range(0, len(M), 64)])  # fmt: skip
    k = np.argsort(-vals, -1)[:, :top]
    return np.max(vals, -1), t[k]


def _rho_max(M, n_phase=64, top=4, steps=60):
    """``max_U rho(U M)`` over the diagonal unitary U (the last phase 0): an n_phase x n_phase
    grid of the two phases, then a pattern search (8 directions, the step halved when none
    improves) from each of its ``top`` best points. For independent complex scalar
    perturbations ``mu(M) = max_U rho(U M)`` (Doyle 1982): a lower bound of mu at any U, equal
    to it at the global maximum, and independent of the D-scaled upper bound under test."""
    _, t = _rho_grid(M, n_phase, top)  # (n, top, 2)
    best = _rho(M, t)
    step = np.full(best.shape, 2 * np.pi / n_phase)
    dirs = np.array([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1)], float)
    for _ in range(steps):
        cand = t[:, :, None, :] + step[..., None, None] * dirs  # (n, top, 8, 2)
        v = _rho(M, cand.reshape(len(M), -1, 2)).reshape(cand.shape[:-1])
        k = np.argmax(v, -1)
        vk = np.take_along_axis(v, k[..., None], -1)[..., 0]
        better = vk > best
        ck = np.take_along_axis(cand, k[..., None, None], -2)[..., 0, :]
        t = np.where(better[..., None], ck, t)
        best = np.where(better, vk, best)
        step = np.where(better, step, step / 2)
    return np.max(best, -1)


def test_simultaneous_disk_margin_against_an_independent_mu_lower_bound(batches):
    """alpha = 1/max_w mu(S - I/2): the D-scaled upper bound under test against the lower bound
    max_U rho(U M): a coarse one at every grid frequency (never above the upper bound, 1e-9) and
    a searched one at the peak (equal to it, 1e-6: the bound is tight, the margin mu's)."""
    w = np.logspace(-2, 2.5, 91)
    n = 0
    for sel, stacked in batches.values():
        L = al.loop_response(stacked, w)
        _, sim = mm.disk_margins(L, w)
        M = mm.sensitivity(L) - 0.5 * np.eye(3)
        lower, _ = _rho_grid(M.reshape(-1, 3, 3), 12)
        upper = mm.mu_upper(M)
        assert np.all(lower <= upper.ravel() * (1 + 1e-9)), np.max(lower / upper.ravel())
        k = np.argmax(upper, -1)  # the peak: there the two bounds meet
        peak = _rho_max(M[np.arange(len(sel)), k])
        assert np.all(peak <= upper[np.arange(len(sel)), k] * (1 + 1e-9))
        np.testing.assert_allclose(1.0 / sim.margin, peak, rtol=1e-6)
        n += len(sel)
    assert n == len(CONFIGS) >= 100


def test_common_delay_margin_against_pade_delayed_loops(batches):
    sel, stacked = batches[True]
    rows = range(0, len(sel), 9)

    def resp(r, w):
        return al.loop_response(al.LoopParts(*(x[r] for x in stacked)), w)

    tau, wc = mm.common_delay_margin(resp, len(sel))
    checked = 0
    for row in rows:
        p = al.LoopParts(*(x[row] for x in stacked))
        undelayed = np.max(np.linalg.eigvals(al.closed_loop_matrix(p)).real)
        if undelayed > 1e-6 or not np.isfinite(tau[row]):
            continue
        P = ct.ss(p.Ap, p.Bp, p.Cp, np.zeros((6, 3)))
        K = ct.ss(p.Ac, p.Bc, p.Cc, p.Dc)

        def growth(t, P=P, K=K):
            num, den = ct.pade(t, 10)
            d = ct.ss(ct.tf(num, den))
            D3 = ct.append(d, d, d)
            return np.max(ct.feedback(P * D3, K, sign=+1).poles().real)

        # (the attitude states no loop reads stay at s = 0: "stable" is within rounding of 0)
        assert growth(0.97 * tau[row]) < 1e-9 < 1e-4 < growth(1.03 * tau[row]), row
        checked += 1
    assert checked >= 3
