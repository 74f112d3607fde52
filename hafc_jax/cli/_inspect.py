"""``hafc inspect OUT.h5``: grid, statuses, done fraction, best and worst combinations."""

from __future__ import annotations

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
    p.set_defaults(func=run)


def _fmt(v) -> str:
    return f"{float(v):.4g}"


def summary(res, n: int = 5) -> str:
    lines = [f"file: {res.path}", f"sweep: {res.attr('name')}  {res.attr('description') or ''}"]
    if getattr(res, "writer", None):
        lines.append(f"writer: {res.writer}")
    lines.append(
        f"code: hafc-jax {res.attr('hafc_jax_version')} (git {str(res.attr('git_commit'))[:10]}"
        f"{', dirty' if res.attr('git_dirty') == 'yes' else ''}), jax {res.attr('jax_version')}, "
        f"numpy {res.attr('numpy_version')}; created {res.attr('created_utc')}"
    )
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
    if RANK_METRIC in res.metric_names:
        ise = res.metric(RANK_METRIC)
        ise = ise[:, RANK_COMPONENT] if ise.ndim > 1 else ise
        ok = done & np.isfinite(ise)
        if status is not None:
            ok &= status == 0
        idx = np.flatnonzero(ok)
        if len(idx):
            order = idx[np.argsort(ise[idx], kind="stable")]
            axes = res.axis_names
            vals = res.values_at(np.arange(res.n))
            head = f"  {'combination':>11}  " + "  ".join(f"{a:>10}" for a in axes)
            head += f"  {'ISE q':>12}"
            for title, rows in (("best", order[:n]), ("worst", order[::-1][:n])):
                lines.append(f"{title} by pitch-rate ISE (status ok):")
                lines.append(head)
                for c in rows:
                    cells = "  ".join(f"{_fmt(vals[a][c]):>10}" for a in axes)
                    lines.append(f"  {c:>11}  {cells}  {ise[c]:>12.5g}")
    lines.append("metrics: " + ", ".join(res.metric_names))
    lines.append("histories: " + (", ".join(res.history_names) or "none"))
    return "\n".join(lines)


def run(args) -> int:
    from hafc_jax.cli.main import UserError
    from hafc_jax.io import Results, ResultsFileError

    try:
        with Results(args.results) as res:
            print(summary(res, max(0, args.n)))
    except ResultsFileError as exc:
        raise UserError(str(exc)) from None
    return 0
