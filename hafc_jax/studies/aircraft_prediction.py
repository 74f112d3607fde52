"""Both predictors of the delay margin against simulation, over damage cases and speeds (issue 20
item 3; ``hafc study aircraft``).

One design (the main job's answer: the direct law with Gamma = 2511.89, mu = 0.136, chosen on
damage case 4 at 100 kt), flown in every damage case 0-6 at 80, 100 and 130 kt EAS (1000 ft),
on the nonlinear GTM of ``studies.prediction.gtm_config`` (10 s, doublet 1-3 s, first-order
actuators with their limits). For each scenario:

- the undelayed run: its status, whether it diverges (``closed_loop.divergence.diverged`` on p, q
  and r), and the PE levels the predictions use;
- the **paper's** prediction: the bounded linear analysis' delay margin at the plant input
  (``plant_delay_margin_s``), the smallest over the three axes (one delay acts on all three);
- the **aircraft's** prediction: the delay margin of one delay on all surfaces of the
  linearised closed loop (``analysis.aircraft_margins``, with the same couplings), and its
  closed loop's growth rate (an unstable undelayed loop has no margin: 0);
- the simulation: the first destabilising delay, from a scan of ``SCAN_S`` (2.5-200 ms every
  2.5 ms, one batch) narrowed by ``ITERATIONS`` bisections between the last stable and the
  first unstable scanned delay (``first_unstable_delay``); beside it the batched bisection in
  log(delay) from [1 ms, 300 ms] alone (``closed_loop.divergence.delay_bisection``), which the
  margin's non-monotonicity in the delay can mislead; and one run at each predicted delay
  (stable there means the prediction was not optimistic there).

A prediction is *conservative* where it lies below the bracket, *optimistic* above it. The
study's verdict per scenario: which predictor is closer to the bracket's geometric middle.
"""

from __future__ import annotations

import time

import numpy as np

from ..analysis import Inputs, aircraft_margins, analyze
from ..analysis.excitation import pe_levels
from ..closed_loop import (
    STATUS_TRIM_FAILED,
    default_params,
    divergence,
    loop_parts_of_runs,
    simulate_batch,
    stack_params,
)
from ._files import write_study
from .prediction import delay_bisection, diverged, gtm_config

DESIGN = {"gamma": 2511.89, "mu": 0.136}  # the main job's answer (README)
CASES = (0, 1, 2, 3, 4, 5, 6)
SPEEDS_KT = (80.0, 100.0, 130.0)
ITERATIONS = 7
SCAN_S = np.arange(2.5e-3, 0.2001, 2.5e-3)  # the delays scanned for the first divergence, s
AXES = (0, 1, 2)


def _predictions(cfg, params, traj, design):
    m = traj.metrics
    pe = pe_levels(np.asarray(m.pe_alpha0), np.asarray(m.pe_alpha1), np.asarray(m.pe_gamma))
    kp, ki = np.asarray(cfg.kp)[None], np.asarray(cfg.ki)[None]
    inputs = Inputs(kp, ki, design["gamma"], design["mu"], 0.0, 0.0, pe["alpha0"], pe["alpha1"],
                    pe["gamma_pe"])  # fmt: skip
    an = analyze(inputs, "direct")
    paper = np.min(an.margins.plant.delay_margin_s, axis=-1)
    parts, converged = loop_parts_of_runs(cfg, params, an.coupling.g, an.coupling.c)
    air = aircraft_margins.analyse(parts)
    aircraft = np.where(air.closed_loop_stable, air.delay_margin_s, 0.0)
    return paper, aircraft, air, converged


def first_unstable_delay(cfg, design, rows, scan, iterations):
    """``closed_loop.divergence.first_unstable_delay`` of the design's runs at ``rows``."""
    return divergence.first_unstable_delay(cfg, [{"gamma": design["gamma"], **r} for r in rows],
                                           scan, iterations, AXES)  # fmt: skip


def _side(pred, lo, hi):
    if not np.isfinite(pred):
        return "none"
    if pred < lo:
        return "conservative"
    if pred > hi:
        return "optimistic"
    return "in bracket"


def run_study(
    design=None,
    cases=CASES,
    speeds=SPEEDS_KT,
    iterations=ITERATIONS,
    scan=SCAN_S,
    plain_bisection=True,
) -> dict:
    """The study's numbers (module docstring); ``plain_bisection=False`` leaves the bisection
    alone out (its columns nan)."""
    design = design or DESIGN
    cfg = gtm_config(mu=design["mu"])
    rows = [{"damage_case": int(k), "eas_kt": float(e)} for k in cases for e in speeds]
    n = len(rows)
    t0 = time.time()
    params = stack_params([default_params(cfg, gamma=design["gamma"], **r) for r in rows])
    traj = simulate_batch(cfg, params)
    status = np.asarray(traj.metrics.status)
    div0 = diverged(cfg, traj, AXES)
    paper, aircraft, air, converged = _predictions(cfg, params, traj, design)
    t1 = time.time()
    b_lo, b_hi = np.full(n, np.nan), np.full(n, np.nan)
    if plain_bisection:
        b_lo, b_hi, _ = delay_bisection([design["gamma"]] * n, iterations, lo=1e-3, cfg=cfg,
                                        rows=rows, axes=AXES)  # fmt: skip
        b_lo, b_hi = np.where(div0, 0.0, b_lo), np.where(div0, 0.0, b_hi)
    lo, hi = first_unstable_delay(cfg, design, rows, np.asarray(scan), iterations)
    lo, hi = np.where(div0, 0.0, lo), np.where(div0, 0.0, hi)
    t2 = time.time()
    at = {}
    for name, pred in (("paper", paper), ("aircraft", aircraft)):
        d = np.clip(np.where(np.isfinite(pred), pred, cfg.delay_max_s), 0.0, cfg.delay_max_s)
        ps = [default_params(cfg, gamma=design["gamma"], delay_s=float(x), **r)
              for x, r in zip(d, rows, strict=True)]  # fmt: skip
        at[name] = ~diverged(cfg, simulate_batch(cfg, stack_params(ps)), AXES)
    t3 = time.time()
    table = []
    for i, r in enumerate(rows):
        trims = bool(converged[i]) and status[i] != STATUS_TRIM_FAILED
        mid = float(np.sqrt(lo[i] * hi[i])) if np.isfinite(hi[i]) and lo[i] > 0 else np.nan
        row = {
            **r, "trims": trims, "status": int(status[i]), "diverges_undelayed": bool(div0[i]),
            "paper_s": float(paper[i]), "aircraft_s": float(aircraft[i]),
            "aircraft_growth_per_s": float(air.growth_rate[i]),
            "aircraft_dominant": [float(air.dominant_real[i]), float(air.dominant_imag[i])],
            "bisected_lo_s": float(lo[i]), "bisected_hi_s": float(hi[i]), "bisected_mid_s": mid,
            "bisection_alone_lo_s": float(b_lo[i]), "bisection_alone_hi_s": float(b_hi[i]),
            "paper_side": _side(paper[i], lo[i], hi[i]),
            "aircraft_side": _side(aircraft[i], lo[i], hi[i]),
            "stable_at_paper_s": bool(at["paper"][i]),
            "stable_at_aircraft_s": bool(at["aircraft"][i]),
        }  # fmt: skip
        if np.isfinite(mid) and mid > 0:
            row["paper_error"] = float(paper[i] / mid - 1.0)
            row["aircraft_error"] = float(aircraft[i] / mid - 1.0)
            row["closer"] = ("aircraft" if abs(row["aircraft_error"]) < abs(row["paper_error"])
                             else "paper")  # fmt: skip
        elif div0[i]:  # no margin at all: the predictor that says so (0) is right
            row["closer"] = "aircraft" if aircraft[i] == 0 else "neither"
        table.append(row)
    return {
        "design": design,
        "run": {
            "config": "studies.prediction.gtm_config",
            "duration_s": cfg.duration_s,
            "dt": cfg.dt,
            "iterations": iterations,
            "scan_s": [float(scan[0]), float(scan[-1]), float(scan[1] - scan[0])],
            "delay_range_s": [1e-3, cfg.delay_max_s],
            "axes_watched": "p, q, r",
        },  # fmt: skip
        "seconds": {
            "undelayed_and_predictions": t1 - t0,
            "bisection": t2 - t1,
            "runs_at_predictions": t3 - t2,
        },  # fmt: skip
        "table": table,
        "summary": _summary(table),
    }


def _summary(table) -> dict:
    ok = [r for r in table if "paper_error" in r]
    out = {"scenarios": len(table), "with_a_bracket": len(ok)}
    for p in ("paper", "aircraft"):
        err = np.array([r[f"{p}_error"] for r in ok])
        out[p] = {
            "closer": sum(r.get("closer") == p for r in table),
            "conservative": sum(r[f"{p}_side"] == "conservative" for r in ok),
            "optimistic": sum(r[f"{p}_side"] == "optimistic" for r in ok),
            "in_bracket": sum(r[f"{p}_side"] == "in bracket" for r in ok),
            "median_error": float(np.median(err)) if err.size else np.nan,
            "unstable_at_own_prediction": sum(not r[f"stable_at_{p}_s"] for r in ok),
        }
    out["diverge_undelayed"] = [f"case {r['damage_case']} {r['eas_kt']:g} kt" for r in table
                                if r["diverges_undelayed"]]  # fmt: skip
    unstable = [r for r in table if r["aircraft_growth_per_s"] > aircraft_margins.STABLE_TOL]
    out["aircraft_predicts_unstable"] = [f"case {r['damage_case']} {r['eas_kt']:g} kt"
                                         for r in unstable]  # fmt: skip
    return out


def markdown(study: dict) -> str:
    d = study["design"]
    lines = [
        f"Direct law, Gamma = {d['gamma']:g}, mu = {d['mu']:g}; GTM, 1000 ft, "
        f"{study['run']['duration_s']:g} s; the first unstable delay from a scan every "
        f"{study['run']['scan_s'][2] * 1e3:g} ms to {study['run']['scan_s'][1] * 1e3:g} ms and "
        f"{study['run']['iterations']} bisections (`hafc study aircraft`).",
        "",
        "| case | EAS kt | undelayed | paper ms | aircraft ms | first unstable delay ms | paper"
        " | aircraft | closer | bisection alone ms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in study["table"]:
        und = "diverges" if r["diverges_undelayed"] else "ok"
        br = f"{r['bisected_lo_s'] * 1e3:.1f}-{r['bisected_hi_s'] * 1e3:.1f}"
        pe = f"{r.get('paper_error', np.nan):+.0%}" if "paper_error" in r else r["paper_side"]
        ae = f"{r.get('aircraft_error', np.nan):+.0%}" if "aircraft_error" in r else "-"
        lines.append(
            f"| {r['damage_case']} | {r['eas_kt']:g} | {und} | {r['paper_s'] * 1e3:.1f} | "
            f"{r['aircraft_s'] * 1e3:.1f} | {br} | {pe} | {ae} | {r.get('closer', '-')} | "
            f"{r['bisection_alone_lo_s'] * 1e3:.1f}-{r['bisection_alone_hi_s'] * 1e3:.1f} |"
        )
    s = study["summary"]
    lines += ["", f"Scenarios: {s['scenarios']}, with a simulated bracket: {s['with_a_bracket']}."]
    for p in ("paper", "aircraft"):
        q = s[p]
        lines.append(
            f"- {p}: closer in {q['closer']}; conservative {q['conservative']}, optimistic "
            f"{q['optimistic']}, in the bracket {q['in_bracket']}; median error "
            f"{q['median_error']:+.0%}; unstable at its own prediction in "
            f"{q['unstable_at_own_prediction']}"
        )
    lines.append(f"- diverge without delay: {', '.join(s['diverge_undelayed']) or 'none'}")
    lines.append("- unstable by the aircraft's linearised loop: "
                 f"{', '.join(s['aircraft_predicts_unstable']) or 'none'}")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(out_dir, quick: bool = False) -> list:
    study = run_study(cases=(0, 2, 4), speeds=(100.0,), iterations=3) if quick else run_study()
    return write_study(study, out_dir, "aircraft_prediction", markdown)
