"""``hafc paper --out docs/figures``: run the paper's sweeps (sweeps/*.toml) and draw its figures.

Each spec's ``[[figure]]`` tables name the PNGs drawn from its results file. Results go to
``--results-dir`` (default out/paper) and are resumed, so a second call redraws without
re-simulating. Root loci (Figs. 8, 9, 12, 15) are ``kind = "rootlocus"`` figures: the analysis
module's locus with the PE levels measured in the named combination, next to the paper's own
(hafc_jax.plotting.root_locus.paper_root_locus_figures). Finally the paper's
claims C1-C6 are judged from the files (hafc_jax/sweep/claims.py) into ``--out``/claims.md.
"""

from __future__ import annotations

from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "paper",
        help="regenerate every paper figure",
        description="Run the paper's sweep specs (sweeps/*.toml) and write every figure PNG.",
    )
    p.add_argument("--out", default="docs/figures", help="figure directory (docs/figures)")
    p.add_argument("--sweeps", default=None, help="spec directory (default: sweeps/)")
    p.add_argument("--results-dir", default="out/paper", help="HDF5 directory (out/paper)")
    p.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="NAME",
        help="only specs whose file name starts with NAME (repeatable)",
    )
    p.add_argument("--overwrite", action="store_true", help="re-run sweeps from scratch")
    p.add_argument("--batch-size", default=None, help="combinations per chunk (default: auto)")
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a base-config key in every sweep (e.g. duration_s=5)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def find_sweeps_dir(given: str | None) -> Path:
    from hafc_jax.cli.errors import UserError

    if given:
        d = Path(given)
        if not d.is_dir():
            raise UserError(f"sweep directory not found: {d}")
        return d
    pkg = Path(__file__).resolve().parents[1]
    for d in (Path("sweeps"), pkg.parent / "sweeps", pkg / "sweeps"):
        if d.is_dir() and any(d.glob("*.toml")):
            return d
    raise UserError("no sweeps/ directory with specs found; pass --sweeps DIR")


def run(args) -> int:
    from hafc_jax.cli._sweep import parse_batch_size, parse_sets
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import ResultsFileError
    from hafc_jax.sweep import Options, SpecError

    batch_size = parse_batch_size(args.batch_size)
    sets = parse_sets(args.sets)
    specs = _selected_specs(args)
    out_dir, res_dir = Path(args.out), Path(args.results_dir)
    _check_outputs(specs, out_dir, res_dir)
    options = Options(batch_size=batch_size, resume=not args.overwrite, overwrite=args.overwrite,
                      progress=not args.no_progress)  # fmt: skip
    first_config = None
    for path in specs:
        try:
            config = _sweep_and_figures(path, sets, res_dir, out_dir, options)
        except (SpecError, ResultsFileError) as exc:
            raise UserError(str(exc)) from None
        first_config = first_config or config
    _paper_root_loci(out_dir, first_config, args.only)
    from hafc_jax.sweep import claims

    table = claims.evaluate(res_dir)
    md, _ = claims.write(table, out_dir)
    print(f"paper claims (thresholds: hafc_jax/sweep/claims.py) -> {md}")
    for c in table:
        print(f"  {c.id}: {c.verdict}")
    return 0


def _selected_specs(args) -> list[Path]:
    """The sweeps directory's specs, those ``--only`` names (a prefix each)."""
    from hafc_jax.cli.errors import UserError

    specs = sorted(find_sweeps_dir(args.sweeps).glob("*.toml"))
    if args.only:
        specs = [s for s in specs if any(s.name.startswith(o) for o in args.only)]
    if not specs:
        raise UserError("no sweep spec selected")
    return specs


def _check_outputs(specs: list[Path], out_dir: Path, res_dir: Path) -> None:
    """The figures' folder and every results file writable, before any sweep runs or any plant
    is built."""
    from hafc_jax.cli.errors import UserError
    from hafc_jax.plotting import OutputPathError, check_output_dir
    from hafc_jax.sweep import SpecError
    from hafc_jax.sweep.budget import check_writable

    try:
        check_output_dir(out_dir)
    except OutputPathError as exc:
        raise UserError(f"--out: {exc}") from None
    try:
        for path in specs:
            check_writable(res_dir / f"{path.stem}.h5")
    except SpecError as exc:
        raise UserError(f"--results-dir: {exc}") from None


def _sweep_and_figures(path: Path, sets: dict, res_dir: Path, out_dir: Path, options):
    """One spec's sweep (resumed where its file exists) and its figures; returns its config."""
    from dataclasses import replace

    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import Results
    from hafc_jax.plotting import OutputPathError, save
    from hafc_jax.plotting.sweep_figures import FigureError, figure
    from hafc_jax.sweep import Engine, load_spec, run_sweep
    from hafc_jax.sweep.backend import closed_loop_backend, metric_names, prepare

    spec = load_spec(path).with_overrides(sets)
    h5 = res_dir / f"{path.stem}.h5"
    config, params, sim, base = closed_loop_backend(spec, path)
    engine = Engine(config, params, sim, prepare=prepare(config), metric_names=metric_names(spec))
    options = replace(options, extra_attrs={"config_path": str(base)})
    report = run_sweep(spec, h5, engine, options)
    print(f"{h5}: {report.n_run} run, {report.n_already_done} already done")
    with Results(h5) as res:
        for fs in spec.figures:
            try:
                fig = figure(res, fs.kind, select_text=fs.select, component=fs.component,
                             weights=fs.weights, metric=fs.metric, x=fs.x, y=fs.y,
                             title=fs.title)  # fmt: skip
                print(save(fig, out_dir / fs.file))
            except (FigureError, OutputPathError) as exc:
                raise UserError(f"{path.name}: figure {fs.file}: {exc}") from None
    return config


def _paper_root_loci(out_dir: Path, config, only) -> None:
    """Figs. 8, 9, 12, 15 as the paper draws them (the analysis module's PE levels); the specs'
    ``rootlocus`` figures are the same loci with the PE levels measured in a simulation."""
    if only or config is None:
        return
    try:
        from hafc_jax.plotting.root_locus import paper_root_locus_figures
    except ImportError:
        print("root loci (Figs. 8, 9, 12, 15): hafc_jax.plotting.root_locus not available")
        return
    for p in paper_root_locus_figures(out_dir, config):
        print(p)
