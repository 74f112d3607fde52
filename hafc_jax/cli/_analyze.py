"""``hafc analyze OUT.h5 [--gamma-mode norm|axis_max|per_axis]``: bounded linear analysis.

For every done combination of a sweep file: the sweep's (k_p, k_i) and learning rates, the PE
levels its runs measured (metrics ``pe_alpha0``, ``pe_alpha1``, ``pe_gamma``), then
``hafc_jax.analysis.analyze_batch``; the results go to the file's ``analysis/`` group
(replaced atomically enough: see ``hafc_jax.io.analysis_store``).
"""

from __future__ import annotations

import json
import math

EQUATIONS = {
    "kp": ("proportional gain K_p (per axis)", "(6)-(7)"),
    "ki": ("integral gain K_i (per axis)", "(6)-(7)"),
    "gamma": ("direct learning rate Gamma", "(15)"),
    "mu": ("e-modification mu", "(15)"),
    "lam": ("indirect learning rate Lambda", "(17)"),
    "r": ("normalisation weight / frozen RLS covariance R", "(18), (22)-(23)"),
    "alpha0": ("PE level of beta_d: window mean of beta_d^T beta_d", "(30)"),
    "alpha1": ("PE level of Theta: window mean of Theta^T Theta", "(62)"),
    "gamma_pe": ("sup ||e^T P b|| over the window", "(29)"),
    "g": ("adaptive coupling on b^T P e", "(28), (61), (70)"),
    "c": ("self-damping of the adaptive signal, 1/s", "(28), (61), (70)"),
    "charpoly": ("det(sI - A), highest power first", "(36), (63), (73)"),
    "eig_real": ("real part of the exact eigenvalues of A, 1/s", "(31), (61), (72)"),
    "eig_imag": ("imaginary part of the exact eigenvalues of A, rad/s", "(31), (61), (72)"),
    "radius_exact": ("convergence radius rho(A^-1) = 1/min|lambda|", "(34)"),
}
_MARGIN_TEXT = {
    "gain_margin": "gain margin (absolute; inf: no phase crossover)",
    "phase_margin_deg": "phase margin, deg (inf: no gain crossover)",
    "delay_margin_s": "delay margin min_i PM_i/w_i over gain crossovers, s",
    "phase_crossover_freq": "frequency of the gain margin, rad/s (nan: none)",
    "gain_crossover_freq": "frequency of the phase margin, rad/s (nan: none)",
    "delay_margin_freq": "frequency of the delay margin, rad/s (nan: none)",
    "closed_loop_stable": "1 if 1 + H = 0 has all roots in the open left half-plane",
}
_LOOPS = {
    "lr": ("learning-rate loop H(s)", "(37)-(38), (64)"),
    "plant": ("loop broken at the plant input (a control delay acts here)", "(31), (61), (72)"),
}
_APPROX_TEXT = {
    "kp_bar": "adaptive proportional gain Kp-bar",
    "ki_bar": "adaptive integral gain Ki-bar",
    "radius": "approximate convergence radius",
    "err_pair": "relative error of the approximate complex pair vs the exact roots",
    "err_real": "relative error of the approximate real root vs the exact roots",
    "err_radius": "relative error of the approximate radius vs rho(A^-1)",
}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "analyze",
        help="add the bounded linear stability analysis to a sweep file",
        description="Bounded linear stability analysis (paper section III) of every done "
        "combination of a sweep file, with the PE levels its runs measured; results go to the "
        "file's analysis/ group (docs/analysis.md).",
    )
    p.add_argument("results", help="sweep results HDF5 (written by `hafc sweep`)")
    p.add_argument(
        "--gamma-mode",
        default=None,  # analysis.excitation.DEFAULT_GAMMA_MODE, resolved in run (no jax here)
        choices=("norm", "axis_max", "per_axis"),
        help="how eq. (29)'s sup ||e^T P b|| is formed from the per-axis sups (default: norm)",
    )
    p.add_argument(
        "--no-aircraft", action="store_true",
        help="leave out the aircraft's closed loop (the aircraft_* fields, 50-85 ms a run; "
        "docs/analysis.md)",
    )  # fmt: skip
    p.set_defaults(func=run)


def field_attrs(origins: dict[str, tuple[str, str, str]]) -> dict[str, dict[str, str]]:
    """``long_name`` and ``equation`` attributes of the stored analysis fields, from where each
    comes in the nested result (``analysis.flat.field_origins``; no name parsing)."""
    from hafc_jax.analysis import REGIMES

    out = {}
    for k, (group, name, field) in origins.items():
        if group == "margins":
            loop, eq = _LOOPS[name]
            text = f"{_MARGIN_TEXT[field]}; {loop}"
        elif group == "approximation":
            _, _, regime, eq = REGIMES[name]
            text = f"{_APPROX_TEXT.get(field, field)} ({name}: {regime})"
        elif field in EQUATIONS:
            text, eq = EQUATIONS[field]
        else:
            out[k] = {}
            continue
        out[k] = {"long_name": text, "equation": eq}
    return out


def sweep_config(res) -> dict:
    """The few config values the analysis needs, from the file's ``config_json``."""
    from hafc_jax.cli.errors import UserError

    raw = res.attr("config_json")
    if not raw:
        raise UserError(f"{res.path} has no config_json attribute (not written by hafc sweep?)")
    try:
        cfg = json.loads(raw)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{res.path}: attribute config_json is not JSON ({exc})") from None
    if not isinstance(cfg, dict):
        raise UserError(f"{res.path}: attribute config_json is not a config (a JSON object)")
    missing = [k for k in ("kp", "ki", "direct", "indirect") if k not in cfg]
    if missing:
        raise UserError(f"{res.path}: config_json lacks {', '.join(missing)}")
    try:
        window = cfg.get("pe_window_s") or [0.0, None]
        window = [math.inf if w is None else float(w) for w in window]  # JSON null: inf
        out = {
            "kp": [float(v) for v in cfg["kp"]],
            "ki": [float(v) for v in cfg["ki"]],
            "direct": bool(cfg["direct"]),
            "indirect": str(cfg["indirect"]),
            "laws": [str(n) for n in cfg.get("laws") or ()],  # empty: direct/indirect name them
            "pe_window_s": window,
        }
    except (TypeError, ValueError) as exc:
        raise UserError(f"{res.path}: config_json has a bad value ({exc})") from None
    if len(out["kp"]) != 3 or len(out["ki"]) != 3 or len(window) != 2:
        raise UserError(f"{res.path}: config_json's kp, ki need 3 values, pe_window_s 2")
    return out


def _check_can_write(path) -> None:
    """The file can take the analysis group: writable, no live sweep writing it, not left open
    by a killed one (resume that first)."""
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import probe_writer
    from hafc_jax.io.superblock import SuperblockError, read_superblock
    from hafc_jax.sweep.budget import BudgetError, check_writable

    try:
        check_writable(path, must_exist=True)
    except BudgetError as exc:
        raise UserError(str(exc)) from None
    live = probe_writer(path)
    if live is not None:
        raise UserError(
            f"{path} is being written by a running sweep ({live.describe()}); analyse it when "
            "the sweep has finished"
        )
    try:
        left_open = read_superblock(path).open_for_writing
    except (SuperblockError, OSError):
        left_open = False
    if left_open:
        raise UserError(
            f"{path} was left open by a sweep that was killed; finish it with `hafc sweep SPEC "
            f"-o {path} --resume` first, then analyse it"
        )


def analyze_file(path, gamma_mode: str | None = None, aircraft: bool = True) -> dict:
    """Run the analysis for the file and store it; returns a summary dict. ``aircraft``: with
    the aircraft's closed loop (``aircraft_*`` fields)."""
    import numpy as np

    from hafc_jax.analysis import Inputs, analyze
    from hafc_jax.analysis.excitation import DEFAULT_GAMMA_MODE, law_label, learning_inputs
    from hafc_jax.analysis.flat import field_origins, flatten_analysis
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import Results, ResultsFileError
    from hafc_jax.io.analysis_store import write_analysis

    gamma_mode = gamma_mode or DEFAULT_GAMMA_MODE
    try:
        with Results(path) as res:
            inp = _analysis_inputs(res, path, gamma_mode)
    except ResultsFileError as exc:
        raise UserError(str(exc)) from None
    _check_can_write(path)  # before the analysis runs, not after
    cfg, law, rows, gains = inp["cfg"], inp["law"], inp["rows"], inp["gains"]
    learn = learning_inputs(inp["params"], law)
    kp = gains.get("kp", np.asarray(cfg["kp"])[None, :])
    ki = gains.get("ki", np.asarray(cfg["ki"])[None, :])
    inputs, law_params = Inputs.split({"kp": kp, "ki": ki, **learn, **inp["pe"]})
    result = analyze(inputs, law, **law_params)
    out = flatten_analysis(result)
    if aircraft:
        aircraft, aircraft_note = aircraft_fields(
            inp["config_json"], inp["run_columns"], result.coupling
        )
    else:
        aircraft, aircraft_note = {}, "not asked for (hafc analyze --no-aircraft)"
    out.update(aircraft)
    attrs = {
        "law": law_label(law),
        "gamma_mode": gamma_mode,
        "pe_window_s": np.asarray(cfg["pe_window_s"], np.float64),
        "description": "bounded linear stability analysis per combination and axis; "
        "docs/analysis.md",
        "equations": "direct (31),(36); indirect (61),(63); hybrid RLS (72),(73)",
    }
    if inp["status"] is not None and np.any(inp["status"] != 0):
        attrs["note"] = "PE levels of failed runs (status != 0) are from their frozen states"
    if aircraft_note:
        attrs["aircraft_note"] = aircraft_note
    texts = {**field_attrs(field_origins(result)), **aircraft_attrs(aircraft)}
    try:
        write_analysis(path, rows, out, texts, attrs)
    except ResultsFileError as exc:
        raise UserError(str(exc)) from None
    return {
        "law": law_label(law),
        "n": int(rows.size),
        **stability_counts(out["eig_real"], out["eig_imag"]),
        "aircraft": aircraft,
        "aircraft_note": aircraft_note,
    }


def _analysis_inputs(res, path, gamma_mode: str) -> dict:
    """What the analysis reads from an open results file: its config and law, the done rows,
    their PE levels, learning rates, per-run gains (where the file has them), status, run
    parameters and the config's JSON. A file it cannot analyse is one line (UserError)."""
    import numpy as np

    from hafc_jax.analysis.excitation import config_law, pe_levels
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import ResultsFileError
    from hafc_jax.tuning.objective import LEARNING_FIELDS

    cfg = sweep_config(res)
    try:
        law = config_law(cfg)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    rows = np.flatnonzero(res.done)
    if rows.size == 0:
        raise UserError(f"{path}: no combination is done yet; nothing to analyse")
    names = ("pe_alpha0", "pe_alpha1", "pe_gamma")
    missing = [m for m in names if m not in res.metric_names]
    if missing:
        raise UserError(f"{path}: metrics {', '.join(missing)} missing (old closed loop?)")
    pe = pe_levels(*(res.metric(m)[rows] for m in names), gamma_mode=gamma_mode)
    params = {}
    for k in LEARNING_FIELDS:  # a file from before a law's field existed lacks it
        try:
            params[k] = res.param(k)[rows]
        except (KeyError, ResultsFileError):
            continue
    # per-run gains where the file has them (Kp, Ki are run parameters: sweepable)
    gains = {}
    for stem in ("kp", "ki"):
        try:
            cols = [res.param(f"{stem}_{a}")[rows] for a in "pqr"]
        except (KeyError, ResultsFileError):  # a file from before gains were per run
            continue
        gains[stem] = np.stack(cols, axis=-1)
    return {
        "cfg": cfg, "law": law, "rows": rows, "pe": pe, "params": params, "gains": gains,
        "status": res.metric("status")[rows] if "status" in res.metric_names else None,
        "run_columns": _run_columns(res, rows), "config_json": res.attr("config_json"),
    }  # fmt: skip


def _run_columns(res, rows) -> dict:
    """Every run parameter the file stores, at ``rows`` (the sweep writes them all)."""
    from hafc_jax.closed_loop import RunParams
    from hafc_jax.io import ResultsFileError

    out = {}
    for k in RunParams._fields:
        try:
            out[k] = res.param(k)[rows]
        except (KeyError, ResultsFileError):
            continue
    return out


def aircraft_fields(config_json, columns: dict, coupling) -> tuple[dict, str]:
    """The linearised closed loop's margins (``analysis.aircraft_margins``) of every analysed
    run, as ``aircraft_*`` fields; ``({}, why)`` where they cannot be made (a file without every
    run parameter, a condition that does not trim)."""
    import numpy as np

    from hafc_jax.analysis import aircraft_margins
    from hafc_jax.closed_loop import (
        ConfigError,
        RunParams,
        default_params,
        loop_parts_of_runs,
        make_config,
    )

    try:
        config = make_config(json.loads(config_json))
    except (ConfigError, TypeError, ValueError) as exc:
        return {}, f"no aircraft analysis: the file's config does not load ({exc})"
    base = default_params(config)
    n = len(np.asarray(coupling.g))
    rp = RunParams(**{k: columns.get(k, np.broadcast_to(getattr(base, k), (n,)))
                      for k in RunParams._fields})  # fmt: skip
    try:
        parts, converged = loop_parts_of_runs(config, rp, *coupling)
    except ValueError as exc:
        return {}, f"no aircraft analysis: {exc}"
    bad = ~converged
    flat = aircraft_margins.flatten(aircraft_margins.analyse(parts))
    for v in flat.values():
        v[bad] = np.nan
    note = (
        f"{int(bad.sum())} runs without an aircraft analysis (their condition did not trim"
        " or their PE levels are not finite)"
    ) * bool(bad.any())
    return {f"aircraft_{k}": v for k, v in flat.items()}, note


def aircraft_attrs(fields: dict) -> dict[str, dict[str, str]]:
    """``long_name`` and ``equation`` of the ``aircraft_*`` fields (docs/analysis.md)."""
    from hafc_jax.analysis.aircraft_margins import field_text

    where = "docs/analysis.md, the aircraft's closed loop"
    return {k: {"long_name": field_text(k.removeprefix("aircraft_")), "equation": where}
            for k in fields}  # fmt: skip


def stability_counts(eig_real, eig_imag) -> dict[str, int]:
    """Runs (rows of ``(N, 3, n)`` eigenvalues) with an eigenvalue in the open right half-plane,
    and the others with one on the imaginary axis. A learning rate of 0 leaves the adaptive
    state frozen: its eigenvalue sits at s = 0 exactly, marginal, not unstable (that run used
    to be counted as "in the closed right half-plane")."""
    import numpy as np

    mag = np.hypot(eig_real, eig_imag)
    tol = 1e-9 * np.maximum(mag, 1.0)
    unstable = np.any(eig_real > tol, axis=(-1, -2))
    marginal = np.any(np.abs(eig_real) <= tol, axis=(-1, -2)) & ~unstable
    return {"n_unstable": int(np.sum(unstable)), "n_marginal": int(np.sum(marginal))}


def run(args) -> int:
    s = analyze_file(args.results, args.gamma_mode, aircraft=not args.no_aircraft)
    print(
        f"{args.results}: analysis/ written for {s['n']} combinations (law {s['law']}); "
        f"{s['n_unstable']} with an eigenvalue in the open right half-plane, "
        f"{s['n_marginal']} with one on the imaginary axis (s = 0 where a learning rate is 0)"
    )
    from hafc_jax.cli._inspect import analysis_lines, read_analysis_fields

    print("\n".join(analysis_lines(read_analysis_fields(args.results))))
    return 0
