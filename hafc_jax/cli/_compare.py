"""``hafc compare A.h5 B.h5``: the same grid in two sweep files (two laws, two configs, two code
versions): a table of metric differences and a difference heatmap (or curve) of one metric.

Only combinations done in both files are compared; the table's statistics use those that ran
without failure (status 0) in both. The grids must be equal (axis names, order and values to a
relative 1e-12); otherwise one line says where they differ.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hafc_jax.parameters import METRICS


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "compare",
        help="compare two sweep files over the same grid",
        description="Table of metric differences (B - A) between two sweep files over the same "
        "grid, and a heatmap (two varying axes) or curve (one) of one metric's difference.",
    )
    p.add_argument("a", help="first results HDF5 (A)")
    p.add_argument("b", help="second results HDF5 (B)")
    p.add_argument(
        "--metric",
        default="ise:q",
        help="metric[:component] or analysis variable of the figure (default: ise:q)",
    )
    p.add_argument("--x", default="", help="grid axis along x of the figure")
    p.add_argument("--y", default="", help="grid axis along y of the heatmap")
    p.add_argument(
        "--select",
        action="append",
        default=[],
        metavar="AXIS=V[,AXIS=V]",
        help="combinations of the figure (as in hafc plot)",
    )
    p.add_argument("--relative", action="store_true", help="draw (B - A) / |A| instead of B - A")
    p.add_argument(
        "-o",
        "--output",
        help="figure path (default: A.vs_B.compare_<metric>.png beside A)",
    )
    p.add_argument("--no-figure", action="store_true", help="print the table only")
    p.set_defaults(func=run)


class GridMismatch(ValueError):
    """Two files whose grids differ (one line)."""


def check_same_grid(ra, rb) -> None:
    """Raise :class:`GridMismatch` unless both files have the same axes and values."""
    na, nb = list(ra.axis_names), list(rb.axis_names)
    if na != nb:
        raise GridMismatch(
            f"the grids differ: {ra.path.name} has axes {', '.join(na)}, {rb.path.name} has "
            f"{', '.join(nb)}"
        )
    if tuple(ra.shape) != tuple(rb.shape):
        raise GridMismatch(
            f"the grids differ: shape {tuple(ra.shape)} in {ra.path.name}, {tuple(rb.shape)} in "
            f"{rb.path.name}"
        )
    axa, axb = ra.axes, rb.axes
    for a in na:
        va, vb = np.asarray(axa[a], float), np.asarray(axb[a], float)
        if va.shape != vb.shape:
            raise GridMismatch(
                f"the grids differ: axis {a} has {va.size} values in {ra.path.name}, {vb.size} "
                f"in {rb.path.name}"
            )
        if not np.allclose(va, vb, rtol=1e-12, atol=0.0):
            i = int(np.flatnonzero(~np.isclose(va, vb, rtol=1e-12, atol=0.0))[0])
            raise GridMismatch(
                f"the grids differ: axis {a} value {i} is {va[i]:g} in {ra.path.name}, "
                f"{vb[i]:g} in {rb.path.name}"
            )


def _columns(res) -> dict[str, np.ndarray]:
    """Every metric as named scalar columns: ``ise:q``, ``hf_fraction``, ... (status apart)."""
    out = {}
    for m in res.metric_names:
        if m == "status":
            continue
        v = res.metric(m)
        if v.dtype.kind not in "fi":
            continue
        if v.ndim == 1:
            out[m] = v.astype(float)
        elif v.ndim == 2:
            labels = res.component_labels(m) or [str(i) for i in range(v.shape[1])]
            for i, lab in enumerate(labels):
                out[f"{m}:{lab}"] = v[:, i].astype(float)
    return out


def relative_difference(a, b) -> np.ndarray:
    """(B - A) / max(|A|, |B|): in [-2, 2], 0 where both are 0, never inf (a value of 0 in A
    against a small one in B is a relative difference of 1, not an overflow)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.maximum(np.abs(a), np.abs(b))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(scale > 0, (b - a) / np.where(scale > 0, scale, 1.0), 0.0)


def difference_table(ra, rb) -> tuple[list[dict], dict]:
    """Rows ``{metric, mean_a, mean_b, max_abs_diff, at_abs, max_rel_diff, at_rel}`` over
    combinations done and ok in both files (``at_*``: the combination where each maximum
    sits; relative differences by ``relative_difference``), and counts ``{both_done, both_ok,
    status_differs}``."""
    done = ra.done & rb.done
    sa = ra.metric("status") if "status" in ra.metric_names else np.zeros(ra.n, int)
    sb = rb.metric("status") if "status" in rb.metric_names else np.zeros(rb.n, int)
    ok = done & (sa == 0) & (sb == 0)
    ca, cb = _columns(ra), _columns(rb)
    rows = []
    for name in [k for k in ca if k in cb]:
        a, b = ca[name][ok], cb[name][ok]
        fin = np.isfinite(a) & np.isfinite(b)
        if not fin.any():
            continue
        d = b[fin] - a[fin]
        rel = np.abs(relative_difference(a[fin], b[fin]))
        k, kr = int(np.argmax(np.abs(d))), int(np.argmax(rel))
        where = np.flatnonzero(ok)[np.flatnonzero(fin)]
        rows.append(
            {
                "metric": name,
                "mean_a": float(np.mean(a[fin])),
                "mean_b": float(np.mean(b[fin])),
                "max_abs_diff": float(np.abs(d[k])),
                "at_abs": int(where[k]),
                "max_rel_diff": float(rel[kr]),
                "at_rel": int(where[kr]),
            }
        )
    counts = {
        "both_done": int(done.sum()),
        "both_ok": int(ok.sum()),
        "status_differs": int(np.sum(done & (sa != sb))),
    }
    return rows, counts


def format_table(rows, counts, name_a: str, name_b: str, coords=None) -> str:
    """The table; ``coords(combination) -> str`` names a combination's grid coordinates."""
    head = (
        f"A = {name_a}, B = {name_b}: {counts['both_done']} combinations done in both, "
        f"{counts['both_ok']} ok in both, {counts['status_differs']} with different status"
    )
    lines = [head, "(max rel: |B - A| / max(|A|, |B|); 'at': the combination of each maximum, "
                   "with its grid coordinates)",
             f"{'metric':<28} {'mean A':>11} {'mean B':>11} {'max |B-A|':>11} {'at':>6} "
             f"{'max rel':>9} {'at':>6}  (coordinates of the max rel)"
             "  [units of A, B, B-A]"]  # fmt: skip
    for r in rows:
        where = coords(r["at_rel"]) if coords else ""
        units = METRICS.get(r["metric"].partition(":")[0], ("",))[0]  # rel is dimensionless
        where += f"  [{units}]" if units else ""
        lines.append(
            f"{r['metric']:<28} {r['mean_a']:>11.4g} {r['mean_b']:>11.4g} "
            f"{r['max_abs_diff']:>11.3g} {r['at_abs']:>6} {r['max_rel_diff']:>9.2g} "
            f"{r['at_rel']:>6}  {where}"
        )
    return "\n".join(lines)


def difference_figure(ra, rb, *, metric, x="", y="", select_text=(), relative=False):
    from hafc_jax.plotting import HeatmapData, heatmap, metric_curves
    from hafc_jax.plotting.sweep_figures import (
        FigureError,
        _metric_values,
        _varying,
        heatmap_grid,
        parse_select,
        select,
        selection_text,
    )

    combos = select(ra, parse_select(list(select_text)))
    combos = combos[rb.done[combos]]
    if combos.size == 0:
        raise FigureError("no combination selected is done in both files")
    za, lab = _metric_values(ra, metric)
    zb, _ = _metric_values(rb, metric)
    diff = relative_difference(za, zb) if relative else zb - za
    what = f"({lab.splitlines()[0]}: B - A)" + (" / max(|A|, |B|)" if relative else "")
    varying = _varying(ra, combos)
    drawn = [a for a in (x, y) if a] or varying[:2]
    for a in drawn:
        if a not in ra.axis_names:
            raise FigureError(f"'{a}' is not a grid axis (axes: {', '.join(ra.axis_names)})")
    sel = selection_text(ra, combos, drawn)
    title = f"{what}\nA = {ra.path.name}, B = {rb.path.name}" + (f" ({sel})" if sel else "")
    if len(drawn) >= 2:
        xu, yu, grid, _ = heatmap_grid(ra, combos, diff, drawn[0], drawn[1])
        if not np.isfinite(grid).any():
            raise FigureError(f"the difference of {metric} is nowhere finite")
        data = HeatmapData(xu, yu, grid, drawn[0], drawn[1])
        return heatmap(data, zlabel=what, title=title, diverging=True)
    others = [a for a in varying if a != drawn[0]]
    if others:
        raise FigureError(
            f"the selection varies {', '.join(others)} besides {drawn[0]}; give --y or --select"
        )
    xs = ra.param(drawn[0])[combos]
    order = np.argsort(xs)
    return metric_curves(
        xs[order], [("", diff[combos][order])], x_axis=drawn[0], ylabel=what, title=title
    )


def run(args) -> int:
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import Results, ResultsFileError
    from hafc_jax.plotting import OutputPathError, check_output, save
    from hafc_jax.plotting.sweep_figures import FigureError

    a, b = Path(args.a), Path(args.b)
    metric_tag = args.metric.replace(":", "-")
    out = Path(args.output or a.with_name(f"{a.stem}.vs_{b.stem}.compare_{metric_tag}.png"))
    if not args.no_figure:
        try:
            check_output(out)
        except OutputPathError as exc:
            raise UserError(f"-o: {exc}") from None
    try:
        with Results(a) as ra, Results(b) as rb:
            try:
                check_same_grid(ra, rb)
            except GridMismatch as exc:
                raise UserError(str(exc)) from None
            rows, counts = difference_table(ra, rb)
            vals = ra.values_at(np.arange(ra.n))
            where = lambda c: ", ".join(f"{k}={vals[k][c]:.4g}" for k in ra.axis_names)  # noqa: E731
            print(format_table(rows, counts, str(a), str(b), where))
            if args.no_figure:
                return 0
            try:
                fig = difference_figure(
                    ra, rb, metric=args.metric, x=args.x, y=args.y,
                    select_text=args.select, relative=args.relative,
                )  # fmt: skip
            except FigureError as exc:
                raise UserError(str(exc)) from None
    except ResultsFileError as exc:
        raise UserError(str(exc)) from None
    save(fig, out)
    print(out)
    return 0
