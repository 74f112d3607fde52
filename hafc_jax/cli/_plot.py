"""``hafc plot OUT.h5 [--kind KIND] [--select AXIS=V,...] [-o fig.png]``: figures from a sweep."""

from __future__ import annotations

from pathlib import Path

KINDS = ("time", "weights", "metric", "heatmap", "rootlocus", "bode", "nyquist")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "plot",
        help="draw figures from a sweep results file",
        description="Time histories (Figs. 4, 6, 10, 13), weight histories (Figs. 5, 7, 11, "
        "14), metric-versus-learning-rate curves and 2-D heatmaps from a sweep's HDF5 file.",
    )
    p.add_argument("results", help="sweep results HDF5")
    p.add_argument("--kind", default="time", help=f"one of {', '.join(KINDS)} (default: time)")
    p.add_argument(
        "--select",
        action="append",
        default=[],
        metavar="AXIS=V[,AXIS=V]",
        help="combinations to draw (repeatable; alternatives OR'ed)",
    )
    p.add_argument("--component", default="q", help="rate component for --kind time (p, q, r)")
    p.add_argument("--weights", default="direct", help="direct or indirect (--kind weights)")
    p.add_argument(
        "--metric",
        default="ise:q",
        help="metric[:component] (metric, heatmap), or a variable of the analysis/ group "
        "written by `hafc analyze`, e.g. plant_delay_margin_s:q",
    )
    p.add_argument("--x", default="", help="grid axis along x (metric, heatmap)")
    p.add_argument("--y", default="", help="grid axis along y (heatmap)")
    p.add_argument("--title", default="", help="figure title")
    p.add_argument(
        "--contour", default=None, metavar="[QUANTITY=]VALUE",
        help="heatmap: a contour line where QUANTITY (default: the drawn one) equals VALUE, "
        "e.g. plant_delay_margin_s:q=0.05 over an ISE map",
    )  # fmt: skip
    p.add_argument(
        "--loop",
        default="plant_input",
        help="bode, nyquist: the analysis loop, plant_input (where a delay acts; default) or "
        "learning_rate (the paper's H); --component picks the axis (default q)",
    )
    p.add_argument(
        "-o",
        "--output",
        help="output figure, any matplotlib format by its extension (default: a PNG next to "
        "the file named from the figure, e.g. RESULTS.heatmap_ise-q_gamma_mu.png); only its "
        "last directory is created",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import Results, ResultsFileError

    if args.kind not in KINDS:
        raise UserError(f"--kind must be one of {', '.join(KINDS)}, got {args.kind!r}")
    if args.weights not in ("direct", "indirect"):
        raise UserError(f"--weights must be direct or indirect, got {args.weights!r}")
    from hafc_jax.io.tune_store import is_tune_file
    from hafc_jax.plotting import OutputPathError, check_output
    from hafc_jax.plotting.sweep_figures import default_output

    tune_file = is_tune_file(args.results)
    out = Path(
        args.output
        or (_tune_png(args.results) if tune_file else None)
        or default_output(
            args.results,
            args.kind,
            metric=args.metric,
            x=args.x,
            y=args.y,
            select=args.select,
            loop=args.loop,
        )
    )

    try:
        check_output(out)  # before the file is read or anything drawn
    except OutputPathError as exc:
        raise UserError(f"-o: {exc}") from None
    if tune_file:  # a `hafc tune` file: iterates and paths (plotting/tuning.py)
        from hafc_jax.io.tune_store import read_tune
        from hafc_jax.plotting import save
        from hafc_jax.plotting.tuning import tune_figure

        try:
            tune = read_tune(args.results)
        except ResultsFileError as exc:
            raise UserError(str(exc)) from None
        print(save(tune_figure(tune, args.title), out))
        return 0
    try:
        with Results(args.results) as res:
            from hafc_jax.plotting.sweep_figures import FigureError, figure

            try:
                fig = figure(
                    res,
                    args.kind,
                    select_text=args.select,
                    component=args.component,
                    weights=args.weights,
                    metric=args.metric,
                    x=args.x,
                    y=args.y,
                    title=args.title,
                    loop=args.loop,
                    contour=args.contour,
                )
            except FigureError as exc:
                raise UserError(str(exc)) from None
    except ResultsFileError as exc:
        raise UserError(str(exc)) from None
    from hafc_jax.plotting import save

    save(fig, out)
    if getattr(fig, "hafc_note", ""):  # e.g. which combination a root locus is drawn for
        print(fig.hafc_note)
    print(out)
    return 0


def _tune_png(results: str) -> str:
    """``out/x.tune.h5`` (hafc tune's default name) -> ``out/x.tune.png``, ``t.h5`` ->
    ``t.tune.png``."""
    p = Path(results)
    stem = p.with_suffix("")
    return str(
        stem.with_suffix(".tune.png") if stem.suffix == ".tune" else p.with_suffix(".tune.png")
    )
