"""The law comparison (issue 19 item 4): every law with a bounded linear analysis, each tuned
for the same scenario set under the same requirement, and the single-case design against the
robust one.

Every case is ``sweeps/tune/robust_direct.toml``'s problem with its own laws and parameters:
the per-axis rates of the law (``gamma_p, gamma_q, gamma_r``, or the indirect law's ``lam_*``)
and its modification (``mu``, ``sigma``, ``nu``, RLS ``r``), over damage cases 0, 1, 3, 4 at 80,
100 and 130 kt; the objective the softmax (T = 0.1) of the scenarios' objectives J_s (ISE over
the three axes, plus the bound barrier, which is 0 for runs that stay within half their bounds);
a predicted delay margin >= 0.05 s on every axis at every scenario, checked by simulation
(``verify``) at every scenario. Each case's answer is then checked (``tuner.check``: the NumPy
analysis and a delay bisection at every scenario).

The single-case design is the direct law's, tuned for damage case 4 at 100 kt alone, then
checked at every scenario of the set: how many it violates, and the price of robustness (the
robust design's J in case 4 at 100 kt over the single-case design's).

The hybrid with the Lyapunov indirect law has no bounded linear analysis (two laws with a
learning rate, ``analysis.coupling.case_of``): it cannot be held to a predicted margin and is
not in the table. ``hafc study laws`` writes ``DIR/robust_laws.{json,md}``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ._files import write_study

TEMPLATE = """
name = "robust_{case}"
base = "configs/gtm_damaged_wing.toml"
[overrides]
duration_s = {duration}
{overrides}
[tune]
steps = {steps}
starts = 2
scan = {scan}
verify = 3
check_iterations = {check}
reduce = "softmax"
temperature = 0.1
[tune.parameters]
{parameters}
[tune.objective]
ise_weights = [1.0, 1.0, 1.0]
[tune.constraints]
min_delay_margin_s = 0.05
min_delay_margin_p_s = 0.05
min_delay_margin_r_s = 0.05
[scenarios]
{scenarios}
"""
RATES = "\n".join(f'gamma_{a} = {{bounds = [10.0, 1e4], coords = "log"}}' for a in "pqr")
LAMS = "\n".join(f'lam_{a} = {{bounds = [1e2, 1e7], coords = "log"}}' for a in "pqr")
MU = 'mu = {bounds = [0.0, 0.5], coords = "linear"}'
CASES = {
    # name: (what it is, overrides, parameters)
    "direct": ("direct, e-modification", 'direct = true\nindirect = "none"', f"{RATES}\n{MU}"),
    "sigma": ("direct, sigma-modification", 'laws = ["sigma"]',
              f'{RATES}\nsigma = {{bounds = [1e-4, 0.02], coords = "log"}}'),
    "ocm": ("optimal control modification", 'laws = ["ocm"]',
            f'{RATES}\nnu = {{bounds = [0.01, 10.0], coords = "log"}}'),
    "hybrid_rls": ("hybrid: direct (e-mod) + RLS", 'direct = true\nindirect = "rls"',
                   f'{RATES}\n{MU}\nr = {{bounds = [0.1, 1e4], coords = "log"}}'),
    "indirect": ("Lyapunov indirect law", 'direct = false\nindirect = "lyapunov"',
                 f'{LAMS}\nr = {{bounds = [0.1, 1e6], coords = "log"}}'),
}  # fmt: skip
SET = "damage_case = [0, 1, 3, 4]\neas_kt = [80.0, 100.0, 130.0]"
NOMINAL = "damage_case = [4]\neas_kt = [100.0]"


def spec_of(case: str, scenarios: str = SET, quick: bool = False):
    from ..tuning.spec import parse_tune_spec

    _, over, params = CASES[case]
    text = TEMPLATE.format(
        case=case, overrides=over, parameters=params, scenarios=scenarios,
        duration=6.0 if quick else 10.0, steps=4 if quick else 40, scan=0 if quick else 3,
        check=1 if quick else 5,
    )  # fmt: skip
    if quick:  # a smoke run: short doublet, so that the checks' windows fit 6 s
        text = text.replace("[overrides]", "[overrides]\ndoublet_start_s = 0.2\n"
                            "doublet_half_period_s = 0.5\npe_window_s = [0.2, 1.5]")  # fmt: skip
    return parse_tune_spec(text)


def evaluate(spec, params: dict, scen) -> dict:
    """``params`` checked at every scenario of ``scen`` (the spec's constraints): the
    per-scenario table, the worst and mean J, the binding scenario and the violations."""
    from ..tuning.tuner import check

    chk = check(spec, params, scen=scen)
    rows = chk["scenarios"]
    J = np.array([r["objective"] for r in rows])
    dm = [min(r[q] for q in ("delay_margin_s", "delay_margin_p_s", "delay_margin_r_s"))
          for r in rows]  # fmt: skip
    violated = [r["scenario"] for r, m in zip(rows, dm, strict=True)
                if m < 0.05 or not r.get("stable_at_min_delay", True) or r["status"]]  # fmt: skip
    return {
        "worst_objective": float(J.max()), "mean_objective": float(np.dot(scen.weights, J)),
        "binding": rows[int(np.argmax(J))]["scenario"], "worst_predicted_dm_s": float(min(dm)),
        "stable_at_limit_everywhere": bool(chk.get("stable_at_min_delay", False)),
        "simulated_dm_lo_s": chk.get("bisected_lo_s"), "violated_in": violated,
        "check_disagrees": bool(chk.get("check_disagrees", False)), "scenarios": rows,
    }  # fmt: skip


def tune_case(case: str, quick: bool = False, scenarios: str = SET) -> dict:
    from ..tuning.tuner import scenarios_of, tune

    spec = spec_of(case, scenarios, quick)
    full = spec_of(case, SET, quick)
    t0 = time.perf_counter()
    res = tune(spec, progress=False)
    seconds = time.perf_counter() - t0
    best = res["best"]
    out = {"law": CASES[case][0], "case": case, "seconds_to_tune": seconds,
           "iterations": res["calls"], "limits": res["limits"],
           "params": best["params"] if best else None,
           "verified": bool(best and best.get("verified_stable_at_min_delay"))}  # fmt: skip
    if best is not None:
        out.update(evaluate(full, best["params"], scenarios_of(full)))
    return out


def compare(quick: bool = False, cases=tuple(CASES)) -> dict:
    """Every law's robust design and the direct law's single-case design (module docstring)."""
    from ..tuning.tuner import scenarios_of

    t0 = time.perf_counter()
    laws = {c: tune_case(c, quick) for c in cases}
    single = tune_case("direct", quick, NOMINAL)
    out = {"laws": laws, "single_case": single, "scenarios": list(scenarios_of(spec_of(
        "direct", SET, quick)).labels), "quick": quick,
        "requirement": "predicted delay margin >= 0.05 s on p, q, r at every scenario, "
                       "verified stable at 0.05 s in simulation",
        "run": {"duration_s": 6.0 if quick else 10.0, "plant": "gtm"}}  # fmt: skip
    robust = laws.get("direct")
    if robust and robust.get("params") and single.get("params"):
        nominal = "damage_case=4, eas_kt=100"

        def at(d):
            return next(r["objective"] for r in d["scenarios"] if r["scenario"] == nominal)

        out["price_of_robustness"] = at(robust) / at(single)
    out["seconds"] = time.perf_counter() - t0
    return out


def markdown(study: dict) -> str:
    """The comparison as markdown tables (docs/study.md)."""
    rows = [*study["laws"].values(), {**study["single_case"], "law": "direct, case 4 only"}]
    lines = [
        f"Requirement: {study['requirement']}; {len(study['scenarios'])} scenarios; the "
        f"objective J_s is the scenario's ISE over p, q and r (plus the bound barrier); "
        f"{study['run']['duration_s']:g} s runs on the GTM.",
        "",
        "| law | design | worst J | mean J | binding scenario | worst predicted DM (s) "
        "| unstable at 0.05 s (simulation) | verified by the tuner | tune (s), iterations |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    n = len(study["scenarios"])
    for r in rows:
        if r.get("params") is None:
            lines.append(f"| {r['law']} | no feasible design | | | | | | | "
                         f"{r['seconds_to_tune']:.0f}, {r['iterations']} |")  # fmt: skip
            continue
        design = ", ".join(f"{k} {v:.4g}" for k, v in r["params"].items())
        unstable = sum(not s.get("stable_at_min_delay", True) for s in r["scenarios"])
        lines.append(
            f"| {r['law']} | {design} | {r['worst_objective']:.3g} | {r['mean_objective']:.3g} "
            f"| {r['binding']} | {r['worst_predicted_dm_s']:.4f} | {unstable} of {n} "
            f"| {'yes' if r['verified'] else 'no'} | {r['seconds_to_tune']:.0f}, "
            f"{r['iterations']} |"
        )
    if "price_of_robustness" in study:
        lines += ["", "Price of robustness (J in case 4 at 100 kt, robust direct design / "
                      f"single-case design): {study['price_of_robustness']:.3g}x."]  # fmt: skip
    return "\n".join(lines) + "\n"


def write(study: dict, out_dir: str | Path) -> list[Path]:
    return write_study(study, out_dir, "robust_laws", markdown)
