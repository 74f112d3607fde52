"""``hafc inspect OUT.h5``: grid, statuses, done fraction, best and worst combinations."""

from __future__ import annotations

import json

import numpy as np

from .. import parameters as _names

STATUS_NAMES = {-1: "not run", **_names.STATUS_NAMES}
RANK_METRIC = "ise"
RANK_COMPONENT = 1  # pitch rate q


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "inspect",
        help="summarise a sweep results file",
        description="Print the grid, status counts, done fraction and the best and worst "
        "combinations by pitch-rate ISE.",
    )
    p.add_argument("results", help="sweep results HDF5")
    p.add_argument("-n", type=int, default=5, help="how many best/worst rows (default 5)")
    p.add_argument("--csv", default=None, metavar="OUT.csv",
                   help="also write every combination's axes, status, metrics and analysis "
                   "as one CSV table (a row a combination)")  # fmt: skip
    p.add_argument("--parquet", default=None, metavar="OUT.parquet",
                   help="the same table as Apache Parquet (needs pyarrow: pip install -e "
                   "'.[parquet]')")  # fmt: skip
    p.add_argument(
        "--weights", default="0,1,0", metavar="WP,WQ,WR",
        help="rank by this weighted sum of the p, q, r ISE (default 0,1,0: pitch)",
    )  # fmt: skip
    p.add_argument(
        "--aircraft", action="store_true",
        help="also print every analysed run's margins of the aircraft's closed loop (hafc "
        "analyze; docs/analysis.md) beside the paper's plant-input delay margin",
    )  # fmt: skip
    p.set_defaults(func=run)


def _fmt(v) -> str:
    return f"{float(v):.4g}"


def _ranking_name(weights) -> str:
    """'pitch-rate ISE' for (0, 1, 0), else the weighted sum written out."""
    w = [float(x) for x in weights]
    if w == [0.0, 1.0, 0.0]:
        return "pitch-rate ISE"
    terms = [f"{x:g} ISE {r}" for x, r in zip(w, "pqr", strict=False) if x]
    return " + ".join(terms) or "ISE"


def summary(res, n: int = 5, weights=(0.0, 1.0, 0.0)) -> str:
    """The file's summary; the best and worst runs ranked by ``weights`` over the p, q, r ISE
    (every axis' ISE shown)."""
    lines = [f"file: {res.path}", f"sweep: {res.attr('name')}  {res.attr('description') or ''}"]
    if getattr(res, "writer", None):
        lines.append(f"writer: {res.writer}")
    lines.append(
        f"code: hafc-jax {res.attr('hafc_jax_version')} (git {str(res.attr('git_commit'))[:10]}"
        f"{', dirty' if res.attr('git_dirty') == 'yes' else ''}), jax {res.attr('jax_version')}, "
        f"numpy {res.attr('numpy_version')}; created {res.attr('created_utc')}"
    )
    lines.append(_run_line(res.attr("config_json")))
    lines.append(f"grid: {' x '.join(str(s) for s in res.shape)} = {res.n} combinations")
    for g in res.grid:
        for a in g["axes"]:
            v = res.axes[a]
            shown = ", ".join(_fmt(x) for x in v[:8]) + (", ..." if len(v) > 8 else "")
            zipped = f"  (zipped in {g['dim']})" if len(g["axes"]) > 1 else ""
            lines.append(f"  {a:<18} [{len(v)}] {shown}{zipped}")
    done = res.done
    lines.append(f"done: {int(done.sum())}/{res.n} ({100.0 * done.mean():.1f}%)")
    status = res.metric("status") if "status" in res.metric_names else None
    if status is not None:
        counts = {
            STATUS_NAMES.get(int(k), str(k)): int(c)
            for k, c in zip(*np.unique(status, return_counts=True), strict=True)
        }
        lines.append("status: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    from ..sweep.robust import file_layout
    from ._robust import robust_lines

    layout = file_layout(res)
    if layout is not None and RANK_METRIC in res.metric_names and status is not None:
        lines += robust_lines(res, layout, weights)  # the scenarios' reductions (issue 19)
    analysis = read_analysis_fields(res.path)
    dm = analysis.get("plant_delay_margin_s") if analysis else None
    if RANK_METRIC in res.metric_names:
        ise3 = res.metric(RANK_METRIC)
        ise3 = ise3 if ise3.ndim > 1 else ise3[:, None]
        w = np.zeros(ise3.shape[1])
        w[: len(weights)] = weights[: ise3.shape[1]]
        ise = ise3 @ w if ise3.shape[1] > 1 else ise3[:, 0]
        ok = done & np.isfinite(ise)
        if status is not None:
            ok &= status == 0
        idx = np.flatnonzero(ok)
        if len(idx):
            order = idx[np.argsort(ise[idx], kind="stable")]
            axes = res.axis_names
            vals = res.values_at(np.arange(res.n))
            head = f"  {'combination':>11}  " + "  ".join(f"{a:>10}" for a in axes)
            comps = "pqr"[: ise3.shape[1]] if ise3.shape[1] == 3 else ""
            head += "".join(f"  {'ISE ' + r:>11}" for r in comps) or f"  {'ISE':>11}"
            head += f"  {'DM q, ms':>9}" if dm is not None else ""
            what = _ranking_name(weights) if comps else "ISE"
            for title, rows in (("best", order[:n]), ("worst", order[::-1][:n])):
                lines.append(f"{title} by {what} (status ok):")
                lines.append(head)
                for c in rows:
                    cells = "  ".join(f"{_fmt(vals[a][c]):>10}" for a in axes)
                    margin = f"  {dm[c, 1] * 1e3:>9.1f}" if dm is not None else ""
                    isecols = "".join(f"  {v:>11.5g}" for v in ise3[c])
                    lines.append(f"  {c:>11}  {cells}{isecols}{margin}")
    lines += analysis_lines(analysis)
    lines.append("metrics: " + ", ".join(res.metric_names))
    lines.append("histories: " + (", ".join(res.history_names) or "none"))
    return "\n".join(lines)


def _run_line(config_json) -> str:
    """The run's plant, laws, step and horizon, from the file's resolved config."""
    try:
        c = json.loads(config_json or "{}")
    except ValueError:
        return "run: (config_json unreadable)"
    laws = c.get("laws") or (["direct"] if c.get("direct") else [])
    if not c.get("laws") and c.get("indirect") not in (None, "none"):
        laws = [*laws, c["indirect"]]
    dt, T = c.get("dt"), c.get("duration_s")
    steps = f" ({round(T / dt)} steps)" if dt and T else ""
    where = ""
    if c.get("plant") in ("gtm", "linear"):
        where = (f", damage case {c.get('damage_case')} at {_fmt(c.get('eas_kt', 'nan'))} kt, "
                 f"{_fmt(c.get('altitude_ft', 'nan'))} ft")  # fmt: skip
    return (f"run: {c.get('plant', '?')} plant, laws {', '.join(laws) or 'none'}, dt {dt} s, "
            f"horizon {T} s{steps}{where}")  # fmt: skip


def read_analysis_fields(path) -> dict:
    from hafc_jax.io import ResultsFileError
    from hafc_jax.io.analysis_store import read_analysis

    try:
        fields, _ = read_analysis(path)
    except ResultsFileError:  # none written yet
        return {}
    return fields


def analysis_lines(fields: dict) -> list[str]:
    """The predicted margins of `hafc analyze`, per rate axis: min, median, max over the
    analysed combinations, and how many closed loops are stable."""
    if not fields or "plant_delay_margin_s" not in fields:
        return ["analysis: none (`hafc analyze FILE` adds the bounded linear analysis)"]
    dm = np.asarray(fields["plant_delay_margin_s"], float)
    out = ["analysis (hafc analyze): predicted delay margin at the plant input, ms "
           "(min / median / max over the analysed runs):"]  # fmt: skip
    for k, r in enumerate("pqr"):
        v = dm[:, k][np.isfinite(dm[:, k])]
        if v.size:
            out.append(f"  {r}: {v.min() * 1e3:.1f} / {np.median(v) * 1e3:.1f} / "
                       f"{v.max() * 1e3:.1f} ({v.size} finite)")  # fmt: skip
    if "plant_closed_loop_stable" in fields:
        st = np.asarray(fields["plant_closed_loop_stable"])
        out.append(f"  closed loop stable on every axis: {int((st == 1).all(axis=1).sum())} of "
                   f"{st.shape[0]}")  # fmt: skip
    if "aircraft_delay_margin_s" in fields:
        out += _aircraft_summary(fields)
    return out


def _spread(v, scale=1.0, fmt=".1f") -> str:
    v = np.asarray(v, float)
    v = v[np.isfinite(v)] * scale
    if not v.size:
        return "none finite"
    return f"{v.min():{fmt}} / {np.median(v):{fmt}} / {v.max():{fmt}} ({v.size} finite)"


def _aircraft_summary(fields: dict) -> list[str]:
    stable = np.asarray(fields["aircraft_closed_loop_stable"], float) == 1
    every = _spread(np.asarray(fields["aircraft_delay_margin_s"], float)[stable], 1e3)
    out = ["aircraft's closed loop (hafc analyze): delay margin, ms, of the stable ones:",
           f"  one delay on all surfaces: {every}"]  # fmt: skip
    dm = np.asarray(fields["aircraft_inputs_delay_margin_s"], float)[stable]
    for k, name in enumerate(("aileron", "elevator", "rudder")):
        out.append(f"  at the {name} alone: {_spread(dm[:, k], 1e3)}")
    a = np.asarray(fields["aircraft_disk_simultaneous_margin"], float)[stable]
    out.append(f"  simultaneous disk margin alpha: {_spread(a, 1.0, '.3f')}")
    out.append(f"  closed loop stable: {int(stable.sum())} of {stable.size}")
    return out


AIRCRAFT_COLUMNS = (
    ("paper DM q ms", "plant_delay_margin_s", 1, 1e3),
    ("DM all ms", "aircraft_delay_margin_s", None, 1e3),
    ("DM ail ms", "aircraft_inputs_delay_margin_s", 0, 1e3),
    ("DM elev ms", "aircraft_inputs_delay_margin_s", 1, 1e3),
    ("DM rud ms", "aircraft_inputs_delay_margin_s", 2, 1e3),
    ("disk ail", "aircraft_disk_margin", 0, 1.0),
    ("disk elev", "aircraft_disk_margin", 1, 1.0),
    ("disk rud", "aircraft_disk_margin", 2, 1.0),
    ("disk all", "aircraft_disk_simultaneous_margin", None, 1.0),
    ("growth 1/s", "aircraft_growth_rate", None, 1.0),
)


def aircraft_table(res, fields: dict) -> str:
    """A markdown table, a row an analysed run: its grid values, simulated status, the paper's
    plant-input delay margin (pitch) and the aircraft loop's margins."""
    if "aircraft_delay_margin_s" not in fields:
        return "aircraft analysis: none (`hafc analyze FILE` adds it)"
    from hafc_jax.closed_loop import STATUS_NAMES

    rows = np.flatnonzero(np.isfinite(np.asarray(fields["aircraft_growth_rate"], float)))
    axes = res.axis_names
    status = res.metric("status") if "status" in res.metric_names else None
    head = [*axes, "status", *(c[0] for c in AIRCRAFT_COLUMNS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i in rows:
        cells = [f"{float(res.param(a)[i]):g}" for a in axes]
        cells.append(STATUS_NAMES.get(int(status[i]), "?") if status is not None else "")
        for _, name, axis, scale in AIRCRAFT_COLUMNS:
            v = np.asarray(fields[name], float)[i]
            v = v if axis is None else v[axis]
            cells.append(f"{v * scale:.4g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def tune_summary(path) -> str:
    """A tune file (`hafc tune -o`): what was tuned, under which constraints, the best point and
    the check by simulation."""
    from hafc_jax.io.tune_store import read_tune

    t = read_tune(path)
    it = t["iterates"]
    n_iter, n_start = it["objective"].shape[:2]
    params = ", ".join(f"{n} ({c})" for n, c in zip(t["names"], t["coords"], strict=False))
    cons = zip(t["constraints"], t["limits"], strict=False)
    lines = [
        f"file: {path}",
        f"tune: {t.get('name', '')}  (method {t.get('method')}, optimizer {t.get('optimizer')})",
        f"parameters: {params}",
        "constraints: " + (", ".join(f"{c} {lim:g}" for c, lim in cons) or "none"),
        f"iterations: {n_iter} x {n_start} starts",
    ]
    best = t.get("best")
    if best:
        params = ", ".join(f"{k} = {v:.6g}" for k, v in (best.get("params") or {}).items())
        lines.append(f"best: {params}; J = {best.get('objective', float('nan')):.6g} "
                     f"(iteration {best.get('iteration')}, start {best.get('start')})")  # fmt: skip
    else:
        lines.append("best: not written (the tune did not finish)")
    check = t.get("check")
    if check:
        lines.append("check by simulation: " + json.dumps(check, default=str)[:400])
    return "\n".join(lines)


def _weights(text: str) -> tuple[float, float, float]:
    from hafc_jax.cli.errors import UserError

    try:
        w = tuple(float(x) for x in text.split(","))
    except ValueError:
        w = ()
    if len(w) != 3 or not all(np.isfinite(w)) or min(w) < 0 or not any(w):
        raise UserError(f"--weights wants three non-negative numbers wp,wq,wr, got {text!r}")
    return w


def run(args) -> int:
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import Results, ResultsFileError
    from hafc_jax.io.tune_store import is_tune_file

    try:
        if is_tune_file(args.results):
            if args.csv or args.parquet or args.weights != "0,1,0":
                raise UserError(
                    "--csv, --parquet and --weights apply to sweep files, not a tune file"
                )
            print(tune_summary(args.results))
            return 0
        weights = _weights(args.weights)
        with Results(args.results) as res:
            print(summary(res, max(0, args.n), weights))
            if args.aircraft:
                print(aircraft_table(res, read_analysis_fields(args.results)))
        if args.csv:
            from hafc_jax.explore.table import write_csv

            try:
                print(f"wrote {write_csv(args.results, args.csv)}")
            except OSError as exc:
                raise UserError(f"--csv: {' '.join(str(exc).split())}") from None
        if args.parquet:
            from hafc_jax.explore.table import write_parquet

            try:
                print(f"wrote {write_parquet(args.results, args.parquet)}")
            except (OSError, ImportError) as exc:
                raise UserError(f"--parquet: {' '.join(str(exc).split())}") from None
    except ResultsFileError as exc:
        raise UserError(str(exc)) from None
    return 0
