"""Prediction against simulation (issue 4, item 6), direct law with mu = 0, linear plant.

(a) frequency: Im of the exact complex pair of (31) for the pitch axis, with the PE level
    ``alpha0`` each run measured, against the dominant frequency of the simulated pitch-rate
    error after the doublet (peak of the Hann-windowed FFT of d omega_e,q / dt over
    ``[t_end_doublet, T]``, less a quintic fit (they suppress the slow real mode);
    parabolic interpolation of the peak; 6% bias at 2 rad/s, <0.1% above 5 rad/s).
(b) delay margin: ``plant_delay_margin_s`` of ``analysis.loop_plant_input`` (the loop a delay
    at the plant input sees when the inversion makes the plant an integrator) and the refined
    ``studies.delay_loop`` margin (real plant matrices, delay on the surfaces), against the
    smallest ``delay_s`` that makes the simulation diverge: batched bisection in log(delay),
    all Gammas in one ``simulate_batch`` per iteration. Where the undelayed ``delay_loop`` closed
    loop is already unstable (max Re > ``UNSTABLE_AT_ZERO_DELAY``) there is no margin: nan, with
    the growth rate in ``refined_undelayed_max_real``. Diverged = status != 0, or the envelope
    of d omega_e,q/dt over the last 1.5 s exceeds that over 1.5-3 s after the doublet.

``python -m hafc_jax.studies.prediction [--quick]`` writes docs/figures/analysis_prediction.png
and docs/figures/analysis_prediction.json. Actuators are ideal and limits wide, as the analysis
assumes (no actuator lag, no saturation). ``--gains study`` repeats it with the GTM study's
k_p = 12, k_i = 36 (analysis_prediction_k12.{png,json}).

``--plant gtm`` runs (b), and (a) on ``History.u_direct``, on the nonlinear GTM instead
(``configs/gtm_damaged_wing.toml``: direct law, mu = 0, k_p = 12, k_i = 36, first-order
actuators with their rate and position limits;
10 s, doublet 1-3 s) and writes docs/figures/analysis_prediction_gtm.{png,json}. Predictions:
``loop_plant_input`` and ``delay_loop`` built from the GTM's linearisation at the damaged trim,
the latter also with the first-order actuator lag in the loop (``actuator_tau_s``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ..analysis import Inputs, analyze_batch
from ..analysis.excitation import pe_levels
from ..closed_loop import (
    build,
    default_params,
    divergence,
    load_config,
    make_config,
    simulate_batch,
    stack_params,
)
from ..closed_loop.divergence import diverged, doublet_end
from ..closed_loop.divergence import rate_error_derivative as _rate_error_derivative
from . import delay_loop

Q = 1  # pitch axis
BASE = dict(
    plant="linear", direct=True, mu=0.0, actuator="ideal", dt=0.002, duration_s=10.0,
    save_every=1, doublet_start_s=0.5, doublet_half_period_s=1.0, pe_window_s=(0.5, 10.0),
    position_limit=(10.0, 10.0, 10.0), rate_limit=(1e3, 1e3, 1e3), delay_max_s=0.45,
)  # fmt: skip


def study_config(**overrides):
    return make_config({**BASE, **overrides})


def dominant_frequency(t, y, t_from, w_min=1.0):
    """Peak frequency (rad/s) of the Hann-windowed FFT of ``y`` over ``t >= t_from``."""
    sel = t >= t_from
    dt = t[1] - t[0]
    n = 1 << 18
    out = []
    for row in np.atleast_2d(y):
        ts = t[sel] - t[sel].mean()
        yy = row[sel] - np.polyval(np.polyfit(ts, row[sel], 5), ts)  # remove the slow modes
        F = np.abs(np.fft.rfft(yy * np.hanning(yy.size), n))
        w = np.fft.rfftfreq(n, dt) * 2 * np.pi
        F[w < w_min] = 0.0
        k = int(np.argmax(F))
        a, b, c = np.log(F[k - 1 : k + 2] + 1e-300)
        shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
        out.append(w[k] + shift * (w[1] - w[0]))
    return np.asarray(out)


def predicted(cfg, gammas, metrics):
    pe = pe_levels(metrics.pe_alpha0, metrics.pe_alpha1, metrics.pe_gamma)
    kp, ki = np.asarray(cfg.kp)[None], np.asarray(cfg.ki)[None]
    g = np.asarray(gammas, float)[:, None]
    inputs = Inputs(kp, ki, g, 0.0, 0.0, 0.0, pe["alpha0"], pe["alpha1"], pe["gamma_pe"])
    return analyze_batch(inputs, "direct")


def frequency_study(gammas, cfg=None):
    cfg = cfg or study_config()
    traj = simulate_batch(cfg, stack_params([default_params(cfg, gamma=g) for g in gammas]))
    t, y = _rate_error_derivative(traj)
    measured = dominant_frequency(t, y, doublet_end(cfg))
    an = predicted(cfg, gammas, traj.metrics)
    pred = np.max(np.abs(an["eig_imag"][:, Q]), axis=-1)
    return {
        "gamma": list(map(float, gammas)),
        "alpha0": an["alpha0"][:, Q].tolist(),
        "predicted_rad_s": pred.tolist(),
        "measured_rad_s": measured.tolist(),
        "status": np.asarray(traj.metrics.status).tolist(),
    }, traj


def delay_bisection(gammas, iterations=7, lo=1e-4, hi=None, cfg=None, rows=None, axes=(Q,)):
    """Batched bisection in log(delay) (``closed_loop.divergence.delay_bisection``); returns
    (lo, hi) brackets per Gamma and the trace. A Gamma is a number (the three axes) or three
    (p, q, r); ``rows``: other run parameters per Gamma (e.g. a scenario's damage case and
    speed); ``axes``: those ``diverged`` watches."""
    cfg = cfg or study_config()
    rows = [{"gamma": g, **r} for g, r in zip(gammas, rows or [{}] * len(gammas), strict=True)]
    return divergence.delay_bisection(cfg, rows, iterations, lo, hi, axes)


def with_actuator_lag(mats, tau):
    """Put a first-order lag ``1 / (tau s + 1)`` per surface between the delay and the plant."""
    Ap, Bp, Cp, Ac, Bc, Cc, Dc = mats
    n, m = Bp.shape
    A = np.block([[Ap, Bp], [np.zeros((m, n)), -np.eye(m) / tau]])
    B = np.vstack([np.zeros((n, m)), np.eye(m) / tau])
    C = np.hstack([Cp, np.zeros((Cp.shape[0], m))])
    return A, B, C, Ac, Bc, Cc, Dc


def refined_margins(cfg, gammas, alpha0, actuator_tau=None, with_freq=False):
    """``delay_loop`` margins; on the GTM plant the 8-state plant is its linearisation at the
    damaged trim (the linear plant of the same flight condition), the inversion its own."""
    md = build(cfg).model
    lin = cfg
    if cfg.plant == "gtm":
        lin = make_config({**cfg.model_dump(), "plant": "linear", "linear_model": "gtm"})
    pp = build(lin).plant_params
    out, freq, growth = [], [], []
    for g, a0 in zip(gammas, alpha0, strict=True):
        mats = delay_loop.loop_matrices(
            np.asarray(pp.A_damaged), np.asarray(pp.B_damaged), np.asarray(md.A1s),
            np.asarray(md.A2s), np.asarray(md.Bs), np.asarray(cfg.kp), np.asarray(cfg.ki),
            g * a0,
        )  # fmt: skip
        if actuator_tau is not None:
            mats = with_actuator_lag(mats, actuator_tau)
        dm, wc, _ = delay_loop.delay_margin(mats)
        out.append(dm)
        freq.append(wc)
        growth.append(np.max(np.linalg.eigvals(delay_loop.closed_loop_matrix(mats)).real))
    if with_freq:  # and the undelayed closed loop's largest real part (1/s)
        return np.asarray(out), np.asarray(freq), np.asarray(growth)
    return np.asarray(out)


# largest real part (1/s) of the undelayed delay_loop closed loop above which it is "unstable at
# zero delay" and has no delay margin (the slow modes outside the rate loop sit near 0 to rounding)
UNSTABLE_AT_ZERO_DELAY = 0.05


def run_record(cfg, grid: dict, iterations: int) -> dict:
    """What every number of a study result stands on: run length, step, plant and grid."""
    return {
        "duration_s": float(cfg.duration_s),
        "dt": float(cfg.dt),
        "plant": cfg.plant,
        "damage_case": int(cfg.damage_case),
        "grid": {k: [float(v) for v in np.asarray(g, float)] for k, g in grid.items()},
        "bisection_iterations": int(iterations),
    }


def run_study(freq_gammas, delay_gammas, iterations, **overrides):
    cfg = study_config(**overrides)
    t0 = time.time()
    freq, _ = frequency_study(freq_gammas, cfg)
    t1 = time.time()
    traj0 = simulate_batch(cfg, stack_params([default_params(cfg, gamma=g) for g in delay_gammas]))
    an = predicted(cfg, delay_gammas, traj0.metrics)
    a0 = an["alpha0"][:, Q]
    lo, hi, trace = delay_bisection(delay_gammas, iterations, cfg=cfg)
    t2 = time.time()
    ref, ref_w, ref_g = refined_margins(cfg, delay_gammas, a0, with_freq=True)
    unstable0 = ref_g > UNSTABLE_AT_ZERO_DELAY
    return {
        "config": {**BASE, **overrides},
        "kp": list(cfg.kp), "ki": list(cfg.ki),
        "run": run_record(cfg, {"gamma_frequency": freq_gammas, "gamma_delay": delay_gammas},
                          iterations),
        "frequency": freq,
        "delay": {
            "gamma": list(map(float, delay_gammas)),
            "alpha0": a0.tolist(),
            "predicted_plant_input_s": an["plant_delay_margin_s"][:, Q].tolist(),
            "predicted_plant_input_freq": an["plant_delay_margin_freq"][:, Q].tolist(),
            # nan where the linearised loop is unstable with zero delay (no margin to report)
            "predicted_refined_s": np.where(unstable0, np.nan, ref).tolist(),
            "predicted_refined_freq": np.where(unstable0, np.nan, ref_w).tolist(),
            "refined_undelayed_max_real": ref_g.tolist(),
            "refined_unstable_at_zero_delay": unstable0.tolist(),
            "refined_crossing_of_unstable_loop_s": np.where(unstable0, ref, np.nan).tolist(),
            "bisected_lo_s": lo.tolist(),
            "bisected_hi_s": hi.tolist(),
            "iterations": iterations,
            "trace": trace,
        },
        "seconds": {"frequency": t1 - t0, "delay": t2 - t1},
    }  # fmt: skip


GTM_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "gtm_damaged_wing.toml"
GTM_OVERRIDES = dict(
    duration_s=10.0, save_every=1, doublet_half_period_s=1.0, pe_window_s=(1.0, 10.0),
    delay_max_s=0.3,
)  # fmt: skip


def gtm_config(**overrides):
    return load_config(GTM_CONFIG, {**GTM_OVERRIDES, **overrides})


def _surface_use(cfg, traj):
    """Max |surface - trim| / position limit and max |surface rate| / rate limit, per run."""
    h = traj.history
    t = np.asarray(h.t[0])
    s = np.asarray(h.surfaces)
    trim = np.asarray(build(cfg).model.surfaces_trim)
    pos = np.max(np.abs(s), axis=1) / np.asarray(cfg.position_limit)
    rate = np.max(np.abs(np.gradient(s, t[1] - t[0], axis=1)), axis=1) / np.asarray(cfg.rate_limit)
    return {
        "max_position_over_limit": np.max(pos, axis=-1).tolist(),
        "max_excursion_from_trim_rad": np.max(np.abs(s - trim), axis=(1, 2)).tolist(),
        "max_rate_over_limit": np.max(rate, axis=-1).tolist(),
    }


def _gtm_frequency(cfg, traj, an):
    """Item 6(a) on the GTM: ``max |Im|`` of the exact roots of (31) (pitch) with each run's PE
    levels against the FFT peak of the pitch component of ``History.u_direct`` (the adaptive
    signal ``u_d = W_d^T beta_d``) over ``[t_end_doublet, T]`` (quintic detrend, Hann window);
    also the peak over the whole PE window (doublet included), and the peak above half the
    predicted frequency (whether the pair is in the signal at all when it is not dominant)."""
    h = traj.history
    t = np.asarray(h.t[0])
    ud = np.asarray(h.u_direct[..., Q])
    te = doublet_end(cfg)
    return {
        "signal": "History.u_direct[..., pitch]",
        "window_s": [te, float(t[-1])],
        "predicted_rad_s": np.max(np.abs(an["eig_imag"][:, Q]), axis=-1).tolist(),
        "predicted_real_of_pair": [
            float(re[np.argmax(np.abs(im))])
            for re, im in zip(an["eig_real"][:, Q], an["eig_imag"][:, Q], strict=True)
        ],
        "measured_rad_s": dominant_frequency(t, ud, te).tolist(),
        # the same peak searched only above half the predicted frequency (is the pair there?)
        "measured_above_half_predicted_rad_s": [
            float(dominant_frequency(t, u, te, w_min=0.5 * wp)[0])
            for u, wp in zip(ud, np.max(np.abs(an["eig_imag"][:, Q]), axis=-1), strict=True)
        ],
        "window_pe_s": list(cfg.pe_window_s),
        "measured_pe_window_rad_s": dominant_frequency(t, ud, cfg.pe_window_s[0]).tolist(),
        "u_direct_rms_window": np.sqrt(np.mean(ud[:, t >= te] ** 2, axis=-1)).tolist(),
    }


def run_gtm_study(gammas, iterations, lo=1e-3):
    """Item 6(b) on the nonlinear GTM: predictions with the PE levels of each undelayed run,
    batched bisection of the destabilising delay; a Gamma whose undelayed run already diverges
    has bisected margin [0, 0]."""
    cfg = gtm_config()
    gammas = np.asarray(gammas, float)
    t0 = time.time()
    traj0 = simulate_batch(cfg, stack_params([default_params(cfg, gamma=g) for g in gammas]))
    div0 = diverged(cfg, traj0)
    an = predicted(cfg, gammas, traj0.metrics)
    a0 = an["alpha0"][:, Q]
    freq = _gtm_frequency(cfg, traj0, an)
    t1 = time.time()
    blo, bhi, trace = delay_bisection(gammas, iterations, lo=lo, cfg=cfg)
    blo, bhi = np.where(div0, 0.0, blo), np.where(div0, 0.0, bhi)
    t2 = time.time()
    # the oscillation that grows just beyond the bracket, and the surfaces' use there
    d_hi = np.where(np.isfinite(bhi) & (bhi > 0), bhi, np.maximum(lo, 0.0))
    d_hi = np.minimum(d_hi, cfg.delay_max_s)
    ps = [default_params(cfg, gamma=g, delay_s=d) for g, d in zip(gammas, d_hi, strict=True)]
    traj_hi = simulate_batch(cfg, stack_params(ps))
    t, y = _rate_error_derivative(traj_hi)
    w_div = dominant_frequency(t, y, doublet_end(cfg))
    t3 = time.time()
    ref, ref_w, ref_g = refined_margins(cfg, gammas, a0, with_freq=True)
    ref_act, ref_act_w, act_g = refined_margins(cfg, gammas, a0, cfg.actuator_tau_s, True)
    # a loop already unstable without delay has no margin (the slow modes outside the rate loop,
    # near 0 to rounding, do not count: threshold 0.05 1/s)
    thr = UNSTABLE_AT_ZERO_DELAY
    ref, ref_act = np.where(ref_g > thr, 0.0, ref), np.where(act_g > thr, 0.0, ref_act)
    wd = np.asarray(traj0.final.W)
    return {
        "plant": "gtm",
        "run": run_record(cfg, {"gamma": gammas}, iterations),
        "config_file": "configs/gtm_damaged_wing.toml",
        "overrides": GTM_OVERRIDES,
        "kp": list(cfg.kp), "ki": list(cfg.ki), "dt": cfg.dt,
        "actuator": cfg.actuator, "actuator_tau_s": cfg.actuator_tau_s,
        "position_limit": list(cfg.position_limit), "rate_limit": list(cfg.rate_limit),
        "frequency": {"gamma": gammas.tolist(), "alpha0": a0.tolist(), **freq},
        "delay": {
            "gamma": gammas.tolist(),
            "alpha0": a0.tolist(),
            "diverged_without_delay": div0.tolist(),
            "status_without_delay": np.asarray(traj0.metrics.status).tolist(),
            "final_Wd_fro": np.linalg.norm(wd.reshape(wd.shape[0], -1), axis=-1).tolist(),
            "saturated_time_s_undelayed": np.asarray(traj0.metrics.saturated_time_s).tolist(),
            "saturated_time_s_diverging_run": np.asarray(
                traj_hi.metrics.saturated_time_s).tolist(),
            "predicted_plant_input_s": an["plant_delay_margin_s"][:, Q].tolist(),
            "predicted_plant_input_freq": an["plant_delay_margin_freq"][:, Q].tolist(),
            "predicted_refined_s": ref.tolist(),
            "predicted_refined_freq": ref_w.tolist(),
            "refined_undelayed_max_real": ref_g.tolist(),
            "refined_actuator_undelayed_max_real": act_g.tolist(),
            "predicted_refined_actuator_s": ref_act.tolist(),
            "predicted_refined_actuator_freq": ref_act_w.tolist(),
            "bisected_lo_s": blo.tolist(),
            "bisected_hi_s": bhi.tolist(),
            "diverging_run_delay_s": d_hi.tolist(),
            "diverging_run_freq_rad_s": w_div.tolist(),
            "surfaces_undelayed": _surface_use(cfg, traj0),
            "surfaces_diverging_run": _surface_use(cfg, traj_hi),
            "iterations": iterations,
            "bracket_s": [lo, cfg.delay_max_s],
            "trace": trace,
        },
        "seconds": {"undelayed": t1 - t0, "bisection": t2 - t1, "diverging_run": t3 - t2,
                    "total": time.time() - t0},
    }  # fmt: skip


def main_gtm(args):
    if args.quick:
        g, it = np.array([1e2, 1e3]), 3
    else:
        g, it = np.array([1e2, 3.16e2, 1e3, 3e3, 1e4]), 10
    if args.iterations is not None:
        it = args.iterations
    res = run_gtm_study(g, it)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "analysis_prediction_gtm.json").write_text(json.dumps(res, indent=1, default=float))
    from ..plotting.root_locus import plot_prediction_gtm

    plot_prediction_gtm(res, out / "analysis_prediction_gtm.png")
    d, f = res["delay"], res["frequency"]
    print(json.dumps(res["seconds"]))
    for i, gi in enumerate(f["gamma"]):
        print(
            f"Gamma {gi:.3g}: pair predicted {f['predicted_rad_s'][i]:.4g} rad/s, u_direct peak "
            f"{f['measured_rad_s'][i]:.4g} rad/s ({f['measured_pe_window_rad_s'][i]:.4g} over "
            f"the PE window; above w_pred/2: {f['measured_above_half_predicted_rad_s'][i]:.4g})"
        )
    for i, gi in enumerate(d["gamma"]):
        print(
            f"Gamma {gi:.3g}: alpha0 {d['alpha0'][i]:.3f}, DM plant-input "
            f"{d['predicted_plant_input_s'][i]:.4g} s, delay_loop {d['predicted_refined_s'][i]:.4g}"
            f" s, + actuator {d['predicted_refined_actuator_s'][i]:.4g} s, bisected "
            f"[{d['bisected_lo_s'][i]:.4g}, {d['bisected_hi_s'][i]:.4g}] s, diverging at "
            f"{d['diverging_run_freq_rad_s'][i]:.3g} rad/s"
        )


def plot(result, path):
    from ..plotting.root_locus import plot_prediction

    plot_prediction(result, path)


# Where the study writes by default (not docs/figures: the committed figures are rewritten
# only when asked, `--out docs/figures`), and the linear plant's gain sets.
DEFAULT_OUT = "out/study"
GAIN_CHOICES = ("soft", "study", "gtm")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer Gammas and iterations")
    ap.add_argument("--out", default=DEFAULT_OUT, help=f"output folder ({DEFAULT_OUT})")
    ap.add_argument(
        "--plant", choices=("linear", "gtm"), default="linear",
        help="gtm: item 6(b) on the nonlinear GTM (analysis_prediction_gtm.*)",
    )  # fmt: skip
    ap.add_argument("--iterations", type=int, default=None, help="bisection iterations (gtm)")
    ap.add_argument(
        "--gains", choices=GAIN_CHOICES, default="soft",
        help="linear plant: soft, k_p = k_i = 3 (the reference run, analysis_prediction.*), or "
        "study, the GTM study's k_p = 12, k_i = 36 (analysis_prediction_k12.*; gtm: its older "
        "name)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if args.plant == "gtm":
        return main_gtm(args)
    if args.quick:
        fg, dg, it = np.array([1e3, 1e4]), np.array([1e2, 1e3]), 4
    else:
        fg, dg, it = np.logspace(2, 5, 7), np.logspace(2, 4, 5), 7
    over, stem = {}, "analysis_prediction"
    if args.gains in ("study", "gtm"):
        over, stem = dict(kp=(12.0, 12.0, 12.0), ki=(36.0, 36.0, 36.0)), "analysis_prediction_k12"
    res = run_study(fg, dg, it, **over)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(res, indent=1, default=float))
    plot(res, out / f"{stem}.png")
    print(json.dumps({k: res[k] for k in ("frequency", "seconds")}, indent=1))
    d = res["delay"]
    for row in zip(d["gamma"], d["predicted_plant_input_s"], d["predicted_refined_s"],
                   d["bisected_lo_s"], d["bisected_hi_s"], strict=True):  # fmt: skip
        g, p, r, lo, hi = row
        print(
            f"Gamma {g:.3g}: DM plant-input {p:.4g} s, refined {r:.4g} s, "
            f"bisected [{lo:.4g}, {hi:.4g}] s"
        )
    print("refined undelayed max Re (1/s):", d["refined_undelayed_max_real"])


if __name__ == "__main__":
    main()
