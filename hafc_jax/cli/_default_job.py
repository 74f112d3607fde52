"""The main job, ``hafc sweep`` with no spec: what the engine is for, in one command.

1. The paper's Fig. 4 curves (``sweep.spec.DEFAULT_SPEC_TOML``: direct law, mu = 0, Gamma =
   0, 10, ..., 1e4, with time histories) into ``OUT_fig04.h5``;
2. a Gamma x mu map (``DEFAULT_MAP_TOML``: 32 x 32 = 1024 combinations, metrics only) into
   ``OUT.h5`` (default ``out/default_sweep.h5``);
3. the bounded linear analysis of every map combination (``hafc analyze``'s code) into the
   map file's ``analysis/`` group;
4. beside the file: the time-history figure and heatmaps of the pitch-rate ISE, the HF
   fraction and the predicted delay margin (plant input, pitch axis), the best combination
   marked, and the map's interactive report (``OUT_report.html``, ``hafc report``);
5. a summary: the combination with the lowest pitch-rate ISE among those that ran without
   failure and keep a predicted delay margin of at least ``DEFAULT_DELAY_MARGIN_S``, next to the
   unconstrained best; also written as ``OUT_summary.json`` with the run length and grid it
   came from.

``--resume`` / ``--overwrite`` / ``--set`` / ``--batch-size`` apply to both sweeps.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import numpy as np

PITCH = 1


def paths(out: str | Path) -> dict[str, Path]:
    """Every file the main job writes, beside the map file ``out``."""
    out = Path(out)
    stem = out.with_suffix("")
    return {
        "map": out,
        "curves": Path(f"{stem}_fig04.h5"),
        "time": Path(f"{stem}_pitch_rate.png"),
        "ise": Path(f"{stem}_map_ise_q.png"),
        "hf": Path(f"{stem}_map_hf_fraction.png"),
        "delay": Path(f"{stem}_map_delay_margin_q.png"),
        "summary": Path(f"{stem}_summary.json"),
        "report": Path(f"{stem}_report.html"),
    }


def best_combinations(res, fields: dict, delay_margin_s: float) -> dict:
    """The lowest pitch-rate ISE among ok runs whose predicted plant-input delay margin on the
    pitch axis is at least ``delay_margin_s`` (closed loop stable), and the unconstrained best
    ok run; each as a dict of its axes, metrics and predicted margin (None where none)."""
    done = res.done
    status = res.metric("status")
    ise3 = res.metric("ise")
    ise = ise3[:, PITCH]
    hf = res.metric("hf_fraction")
    dm = np.asarray(fields["plant_delay_margin_s"])[:, PITCH]
    stable = np.asarray(fields["plant_closed_loop_stable"])[:, PITCH] == 1
    ok = done & (status == 0) & np.isfinite(ise)
    keeps = ok & stable & np.isfinite(dm) & (dm >= delay_margin_s)

    def describe(mask):
        if not mask.any():
            return None
        c = int(np.flatnonzero(mask)[np.argmin(ise[mask])])
        return {
            "combination": c,
            **{a: float(res.param(a)[c]) for a in res.axis_names},
            "ise_q": float(ise[c]),
            "ise_p": float(ise3[c, 0]),  # roll and yaw beside the ranked pitch (issue 22)
            "ise_r": float(ise3[c, 2]),
            "hf_fraction": float(hf[c]),
            "predicted_delay_margin_s": float(dm[c]),
            "closed_loop_stable": bool(stable[c]),
        }

    return {
        "required_delay_margin_s": float(delay_margin_s),
        "n_ok": int(ok.sum()),
        "n_keep_margin": int(keeps.sum()),
        "best_keeping_margin": describe(keeps),
        "best_unconstrained": describe(ok),
    }


def _line(b: dict | None) -> str:
    if b is None:
        return "none"
    dm = b["predicted_delay_margin_s"]
    dm_txt = f"{dm * 1e3:.0f} ms" if np.isfinite(dm) else "inf"
    return (
        f"Gamma = {b['gamma']:g}, mu = {b['mu']:g} (combination {b['combination']}): pitch ISE "
        f"{b['ise_q']:.3g} (rad/s)^2 s (roll {b['ise_p']:.3g}, yaw {b['ise_r']:.3g}), HF "
        f"{b['hf_fraction']:.3f}, predicted delay margin {dm_txt}"
    )


def run_default_job(args, run_spec, curves_spec=None, map_spec=None, delay_margin_s=None) -> int:
    """The main job (module docstring); ``run_spec(args)`` runs one sweep spec (``hafc sweep``'s
    own: ``cli._sweep.run``, given so that this module does not import it back)."""
    from hafc_jax.cli._analyze import analyze_file
    from hafc_jax.sweep.spec import (
        DEFAULT_DELAY_MARGIN_S,
        DEFAULT_OUTPUT,
        default_map_spec,
        default_spec,
    )

    t0 = time.perf_counter()
    curves_spec = curves_spec or default_spec()
    map_spec = map_spec or default_map_spec()
    delay_margin_s = DEFAULT_DELAY_MARGIN_S if delay_margin_s is None else delay_margin_s
    p = paths(args.output or DEFAULT_OUTPUT)
    for spec, out in ((curves_spec, p["curves"]), (map_spec, p["map"])):
        sub = copy.copy(args)
        sub.spec, sub.spec_obj, sub.output = None, spec, str(out)
        run_spec(sub)
    t_sweeps = time.perf_counter() - t0
    # the paper's analysis only: the job picks by its plant-input margin, and the aircraft's
    # loop (about a minute for the 1,024 runs) is `hafc analyze FILE` away
    summary = analyze_file(p["map"], aircraft=False)
    print(f"{p['map']}: analysis/ written for {summary['n']} combinations (law {summary['law']})")
    best, config = _figures(p, delay_margin_s)
    from hafc_jax.explore.report import write_report

    write_report(p["map"], p["report"])
    for key in ("time", "ise", "hf", "delay", "report"):
        print(p[key])
    best["run"] = {
        "file": str(p["map"]),
        "duration_s": config.get("duration_s"),
        "dt": config.get("dt"),
        "plant": config.get("plant"),
        "damage_case": config.get("damage_case"),
        "grid": {a.name: list(a.values) for a in map_spec.axes},
    }
    p["summary"].write_text(json.dumps(best, indent=1, allow_nan=True) + "\n")
    req = f"{delay_margin_s * 1e3:.0f} ms"
    print(
        f"best pitch tracking that keeps a predicted delay margin >= {req} (plant input, pitch "
        f"axis; {best['n_keep_margin']} of {best['n_ok']} ok runs keep it):\n  "
        f"{_line(best['best_keeping_margin'])}\n"
        f"best pitch tracking without the margin requirement:\n  "
        f"{_line(best['best_unconstrained'])}"
    )
    print(
        f"main job: {time.perf_counter() - t0:.0f} s ({t_sweeps:.0f} s of sweeps); "
        f"summary {p['summary']}"
    )
    return 0


def _figures(p: dict, delay_margin_s: float):
    """Fig. 4's time history and the three maps (ISE, HF, predicted delay margin, the best
    design keeping the margin marked); returns the best designs and the map's config."""
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import Results, ResultsFileError
    from hafc_jax.io.analysis_store import read_analysis
    from hafc_jax.plotting import save
    from hafc_jax.plotting.sweep_figures import FigureError, figure, heatmap_figure, select

    try:
        fields, _ = read_analysis(p["map"])
        with Results(p["curves"]) as res:
            title = "Fig. 4: pitch rate, direct adaptive law (μ = 0), damaged GTM"
            save(figure(res, "time", title=title), p["time"])
        with Results(p["map"]) as res:
            best = best_combinations(res, fields, delay_margin_s)
            b = best["best_keeping_margin"]
            req = f"{delay_margin_s * 1e3:.0f} ms"
            marks = [(b["gamma"], b["mu"], f"lowest ISE keeping a {req} delay margin")] if b else []
            combos = select(res, [])
            for key, metric, what in (
                ("ise", "ise:q", "pitch-rate ISE, (rad/s)$^2$ s"),
                ("hf", "hf_fraction", "HF fraction of the pitch-rate error"),
                ("delay", "plant_delay_margin_s:q", "predicted delay margin at the plant, s"),
            ):
                contour = (delay_margin_s, f"predicted delay margin = {req}")
                fig = heatmap_figure(
                    res,
                    combos,
                    metric=metric,
                    x="gamma",
                    y="mu",
                    title=f"Direct law on the damaged GTM: {what}",
                    marks=marks,
                    contour=contour if key == "delay" else None,
                )
                save(fig, p[key])
            config = json.loads(res.attr("config_json"))
    except (FigureError, ResultsFileError, KeyError) as exc:
        raise UserError(str(exc)) from None
    return best, config
