"""The single-case design against the robust design (issue 19, ``hafc study robust``).

From an analysed sweep with scenarios (``sweeps/robust_direct_scenarios.toml``: the direct
law's Gamma x mu over damage cases 0-6 at 80, 100, 130 kt), under a requirement on the
predicted delay margin at the plant input, pitch axis (``plant_delay_margin_s:q``, the main
job's requirement):

- the **single-case** design: the lowest pitch ISE in the nominal scenario alone (damage case 4
  at 100 kt, the paper's) among the design points that are ok there and meet the requirement
  there;
- the **robust** design: the lowest worst-case pitch ISE over the scenarios among the design
  points ok in every scenario and meeting the requirement in every scenario (scenarios that no
  design point survives, or that do not trim, left out and named);
- each evaluated on every scenario (ISE, HF, predicted delay margin, status), the number of
  scenarios where each violates the requirement, and the price of robustness (the robust
  design's nominal ISE over the single-case design's).

A grid study (the design points of the sweep), not a tuned answer: ``hafc tune`` over
scenarios is issue 19's item 2 for grad/tune, not done yet.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import Results
from ..io.analysis_store import read_analysis
from ..sweep import robust
from ._files import write_study

NOMINAL = {"damage_case": 4.0, "eas_kt": 100.0}
PITCH = 1


def _scenario_of(res, layout, where: dict) -> int:
    axes = [str(a) for a in res.grid[-1]["axes"]]
    for s in range(layout.n_scenarios):
        vals = {a: float(res.param(a)[s]) for a in axes}
        if all(vals.get(k) == v for k, v in where.items()):
            return s
    raise ValueError(f"no scenario {where} in {res.path}")


def compare(path: str | Path, *, min_delay_margin_s: float = 0.05, nominal=None) -> dict:
    """The study's numbers (module docstring) from the analysed scenario sweep at ``path``."""
    nominal = nominal or NOMINAL
    fields, _ = read_analysis(path)
    with Results(path) as res:
        layout = robust.file_layout(res)
        if layout is None:
            raise ValueError(f"{path} has no [scenarios]")
        status = res.metric("status")
        ise = res.metric("ise")[:, PITCH]
        hf = res.metric("hf_fraction")
        design_axes = [a for a in res.axis_names if a not in res.grid[-1]["axes"]]
        S, D = layout.n_scenarios, int(np.prod(layout.design_shape))
        design = {a: res.param(a).reshape(D, S)[:, 0] for a in design_axes}
        s_nom = _scenario_of(res, layout, nominal)
        labels = layout.labels
    dm = np.asarray(fields["plant_delay_margin_s"])[:, PITCH]
    st, ise2, hf2, dm2 = (np.asarray(x).reshape(D, S) for x in (status, ise, hf, dm))
    skip = robust.lost(layout, status) | robust.excluded(layout, status)
    ok = (st == 0) & (dm2 >= min_delay_margin_s)
    single_ok = ok[:, s_nom]
    robust_ok = np.all(ok[:, ~skip], axis=1)
    # the worst case over the kept scenarios (a diverged one the worst): sweep/robust.py's
    worst_ise = robust.reduce(layout, ise, status, "ise", skip=skip)["worst"].reshape(D)
    worst_dm = robust.reduce(layout, dm, status, "plant_delay_margin_s", skip=skip)["worst"]
    worst_dm = worst_dm.reshape(D)
    picks = {}
    if single_ok.any():
        picks["single_case"] = int(np.flatnonzero(single_ok)[np.argmin(ise2[single_ok, s_nom])])
    if robust_ok.any():
        picks["robust"] = int(np.flatnonzero(robust_ok)[np.argmin(worst_ise[robust_ok])])
    out = {
        "file": str(path),
        "requirement": f"plant_delay_margin_s:q >= {min_delay_margin_s:g} s (predicted)",
        "nominal": labels[s_nom],
        "scenarios": list(labels),
        "left_out": [labels[s] for s in np.flatnonzero(skip)],
        "designs": {},
    }
    for name, d in picks.items():
        viol = [labels[s] for s in np.flatnonzero(~skip) if not ok[d, s]]
        out["designs"][name] = {
            "design": {a: float(v[d]) for a, v in design.items()},
            "nominal_ise_q": float(ise2[d, s_nom]),
            "worst_ise_q": float(worst_ise[d]),
            "worst_dm_q_s": float(worst_dm[d]),
            "violated_in": viol,
            "per_scenario": [
                {
                    "scenario": labels[s],
                    "status": int(st[d, s]),
                    "ise_q": float(ise2[d, s]),
                    "hf_fraction": float(hf2[d, s]),
                    "dm_q_s": float(dm2[d, s]),
                }
                for s in range(S)
            ],  # fmt: skip
        }
    if len(picks) == 2:
        out["price_of_robustness"] = (
            out["designs"]["robust"]["nominal_ise_q"]
            / out["designs"]["single_case"]["nominal_ise_q"]
        )
    return out


def markdown(study: dict) -> str:
    """The study as a markdown table (docs/study.md's section)."""
    d = study["designs"]
    lines = [
        f"Requirement: {study['requirement']}; nominal scenario: {study['nominal']}; "
        f"{len(study['scenarios'])} scenarios, left out (no design survives or no trim): "
        + (", ".join(study["left_out"]) or "none")
        + ".",
        "",
        "| design | " + " | ".join(d) + " |",
        "|---|" + "---|" * len(d),
    ]
    rows = [
        ("design point", lambda x: ", ".join(f"{k} = {v:g}" for k, v in x["design"].items())),
        ("pitch ISE, nominal", lambda x: f"{x['nominal_ise_q']:.3g}"),
        ("pitch ISE, worst", lambda x: f"{x['worst_ise_q']:.3g}"),
        ("predicted DM q, worst (s)", lambda x: f"{x['worst_dm_q_s']:.4f}"),
        ("scenarios violating the requirement", lambda x: f"{len(x['violated_in'])}"),
    ]
    for title, f in rows:
        lines.append(f"| {title} | " + " | ".join(f(x) for x in d.values()) + " |")
    if "price_of_robustness" in study:
        lines += ["", f"Price of robustness (nominal ISE, robust / single-case): "
                      f"{study['price_of_robustness']:.3g}x."]  # fmt: skip
    return "\n".join(lines) + "\n"


def write(study: dict, out_dir: str | Path) -> list[Path]:
    return write_study(study, out_dir, "robust_direct", markdown)
