"""Turbulence and the learning rate (issue 20 item 4; ``hafc study turbulence``).

From the sweep ``sweeps/turbulence_gamma.toml`` (the direct law's Gamma, mu = 0, in Dryden
turbulence of W20 = 0, 15, 30, 45 kt, three noise seeds, damage case 4 at 100 kt, 10 s): per
Gamma and intensity the mean over the seeds (and their spread) of the pitch- and roll-rate ISE,
the pitch-rate error's high-frequency fraction (HF), the elevator's high-frequency fraction and
its energy (surface activity), and the runs that left their bounds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io import Results
from ._files import write_study

ROLL, PITCH = 0, 1


def table(path: str | Path) -> dict:
    """The study's numbers (module docstring) from the sweep file at ``path``."""
    with Results(path) as res:
        gamma = res.param("gamma_q")
        w20 = res.param("turbulence_w20_kt")
        status = res.metric("status")
        ise = res.metric("ise")
        hf = res.metric("hf_fraction")
        hf_e = res.metric("hf_fraction_elevator")
        energy = res.metric("elevator_energy")
        duration = float(json.loads(res.attr("config_json"))["duration_s"])
    rows = []
    for g in np.unique(gamma):
        for w in np.unique(w20):
            sel = (gamma == g) & (w20 == w)
            ok = sel & (status == 0)

            def stat(x, ok=ok):
                v = x[ok]
                return [float(np.mean(v)), float(np.std(v))] if v.size else [np.nan, np.nan]

            rows.append({
                "gamma": float(g), "w20_kt": float(w), "runs": int(sel.sum()),
                "diverged": int((sel & (status != 0)).sum()),
                "ise_q": stat(ise[:, PITCH]), "ise_p": stat(ise[:, ROLL]), "hf_q": stat(hf),
                "hf_elevator": stat(hf_e), "elevator_energy": stat(energy),
            })  # fmt: skip
    return {"source": str(path), "duration_s": duration, "table": rows}


def markdown(study: dict) -> str:
    lines = [
        "| Gamma | W20 kt | pitch ISE | roll ISE | HF (q error) | HF (elevator) | elevator energy"
        " rad^2 s | diverged |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in study["table"]:

        def f(k, fmt=".3g", r=r):
            m, s = r[k]
            return f"{m:{fmt}} ± {s:.1g}"

        lines.append(
            f"| {r['gamma']:g} | {r['w20_kt']:g} | {f('ise_q')} | {f('ise_p')} | "
            f"{f('hf_q', '.3f')} | {f('hf_elevator', '.3f')} | {f('elevator_energy')} | "
            f"{r['diverged']} of {r['runs']} |"
        )
    return "\n".join(lines) + "\n"


def write(study: dict, out_dir) -> list[Path]:
    return write_study(study, out_dir, "turbulence_gamma", markdown)
