"""``hafc sweep [SPEC.toml] [-o OUT.h5] [--resume] [--overwrite] [--batch-size N] [--set k=v]``.

With no spec, runs the main job (hafc_jax/cli/_default_job.py): the paper's Fig. 4 curves and a
Gamma x mu map on the damaged GTM, the analysis of the map, its figures and a summary.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="run a grid of closed-loop simulations into an HDF5 file",
        description="Run a sweep spec (TOML; default: the paper's Fig. 4 study) chunk by chunk "
        "into a resumable HDF5 file (schema: docs/hdf5.md).",
    )
    p.add_argument(
        "spec",
        nargs="?",
        help="sweep spec TOML (default: the main job, the Fig. 4 curves and a Gamma x mu map "
        "with its analysis and figures)",
    )
    p.add_argument("-o", "--output", help="output HDF5 (default: out/<spec name>.h5)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--batch-size", default=None, help="combinations per chunk (default: auto)")
    p.add_argument(
        "--cluster",
        default=None,
        metavar="ADDRESS|local:N",
        help="run on Dask: a scheduler address, or local:N for N local worker processes "
        '(docs/cluster.md; needs pip install -e ".[cluster]")',
    )
    p.add_argument(
        "--block-size",
        default=None,
        help="with --cluster: combinations per task, whole chunks (default: ~4 tasks a worker)",
    )
    p.add_argument(
        "--shard-dir",
        default=None,
        help="with --cluster: where tasks write their shards (default: OUT.h5.shards; on a "
        "file system every worker sees)",
    )
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a base-config key (value parsed as TOML); repeatable",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--memory-cap",
        default=None,
        metavar="SIZE",
        help="most memory the sweep's data may take, e.g. 2GiB (default: $HAFC_MEMORY_CAP, "
        "else half the available memory); checked before anything runs",
    )
    p.add_argument(
        "--max-file-size",
        default=None,
        metavar="SIZE",
        help="most bytes the results file may take (default: $HAFC_MAX_FILE_SIZE, else the "
        "free disk space)",
    )
    p.set_defaults(func=run)


def parse_sets(items: list[str]) -> dict:
    """``--set KEY=VALUE`` items -> flat config overrides, parsed as the closed loop parses them
    (``closed_loop.parse_overrides``: TOML values, bare words as strings)."""
    from hafc_jax.cli.errors import UserError
    from hafc_jax.closed_loop import ConfigError, parse_overrides

    try:
        return parse_overrides(items)
    except ConfigError as exc:
        raise UserError(f"--set expects KEY=VALUE: {exc}") from None


def _load(path, load_spec):
    """load_spec, with a file that is not text (binary, not UTF-8) as a one-line error."""
    from hafc_jax.sweep import SpecError

    try:
        _precheck_counts(path)
        return load_spec(path)
    except UnicodeDecodeError:
        raise SpecError(f"{path} is not a text (UTF-8) TOML file") from None
    except IsADirectoryError:
        raise SpecError(f"sweep spec {path} is a directory") from None


def _precheck_counts(path) -> None:
    """Refuse a generated axis too long to hold (``{linspace = [0, 1, 1e10]}``) before the spec
    parser makes its values: each value takes 8 bytes and the grid's bookkeeping 24 a
    combination (hafc_jax.sweep.budget), against the memory cap."""
    import math
    import tomllib

    from hafc_jax._textfile import loads_toml, read_text
    from hafc_jax.sweep import SpecError, budget

    try:
        data = loads_toml(read_text(path, "sweep spec", SpecError))
    except (tomllib.TOMLDecodeError, SpecError):
        return  # the spec parser reports it
    grid = data.get("grid") if isinstance(data, dict) else None
    if not isinstance(grid, dict):
        return
    sizes = []
    for name, raw in grid.items():
        n = 1
        if isinstance(raw, dict):
            for kind in ("linspace", "logspace"):
                triple = raw.get(kind)
                if isinstance(triple, list) and len(triple) == 3 and isinstance(triple[2], int):
                    n = max(n, triple[2])
        elif isinstance(raw, list):
            n = len(raw)
        sizes.append(max(1, n))
        if n * 8 * 4 > budget.memory_cap():
            raise budget.BudgetError(
                f"{path}: grid.{name} asks for {n:.4g} values, more than the memory cap holds"
            )
    if math.prod(sizes) > 2**62:
        raise budget.BudgetError(f"{path}: the grid has {math.prod(sizes):.4g} combinations")


def parse_batch_size(raw):
    from hafc_jax.cli.errors import UserError

    if raw is None:
        return None
    try:
        n = int(raw)
    except ValueError:
        raise UserError(f"--batch-size must be a positive integer, got {raw!r}") from None
    if n < 1:
        raise UserError(f"--batch-size must be a positive integer, got {raw!r}")
    return n


def _cluster_options(args):
    """``--cluster/--block-size/--shard-dir`` -> the ``sweep.cluster.Cluster`` to run on (None
    without --cluster); Dask missing is one line naming the extra to install."""
    from hafc_jax.cli.errors import UserError

    cluster = getattr(args, "cluster", None)
    block_raw, shard_dir = getattr(args, "block_size", None), getattr(args, "shard_dir", None)
    if cluster is None:
        if block_raw is not None or shard_dir is not None:
            raise UserError("--block-size and --shard-dir go with --cluster")
        return None
    from hafc_jax.sweep.cluster import Cluster, ClusterError, require_dask

    try:
        require_dask()
    except ClusterError as exc:
        raise UserError(str(exc)) from None
    block = None
    if block_raw is not None:
        try:
            block = int(block_raw)
        except ValueError:
            block = 0
        if block < 1:
            raise UserError(f"--block-size must be a positive integer, got {block_raw!r}")
    return Cluster(address=cluster, block_size=block, shard_dir=shard_dir)


def run(args) -> int:
    if not args.spec and getattr(args, "spec_obj", None) is None:  # the main job: two sweeps,
        from hafc_jax.cli._default_job import run_default_job  # the analysis, figures, summary

        return run_default_job(args, run)
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import ResultsFileError
    from hafc_jax.sweep import SpecError, run_sweep

    if args.resume and args.overwrite:
        raise UserError("--resume and --overwrite exclude each other")
    batch_size = parse_batch_size(args.batch_size)
    sets = parse_sets(args.sets)
    cluster = _cluster_options(args)
    try:
        spec, out = _spec_and_output(args, sets)
        options = _checked_options(args, spec, out, batch_size)
        engine, base = _engine(args, spec)
        options = replace(options, extra_attrs={"config_path": str(base)})
        if cluster is None:
            report = run_sweep(spec, out, engine, options)
        else:
            from hafc_jax.sweep.cluster import run_cluster_sweep

            report = run_cluster_sweep(spec, out, engine, cluster, options)
    except (SpecError, ResultsFileError) as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        print(
            f"hafc sweep: finished chunks are kept in {out}; continue with --resume",
            file=sys.stderr,
        )
        raise
    _print_report(out, report)
    if spec.scenarios is not None:
        _print_robust(out)
    return 0


def _spec_and_output(args, sets: dict):
    """The sweep spec (the file's, the object the default job passes, or the default) with
    ``--set`` applied, and the output path; an existing output needs --resume or --overwrite."""
    from hafc_jax.cli.errors import UserError
    from hafc_jax.sweep import DEFAULT_OUTPUT, default_spec, load_spec

    if args.spec:
        spec = _load(args.spec, load_spec)
        out = Path(args.output or f"out/{spec.name}.h5")
    else:
        spec = getattr(args, "spec_obj", None) or default_spec()
        out = Path(args.output or DEFAULT_OUTPUT)
    spec = spec.with_overrides(sets)
    if out.exists() and not (args.resume or args.overwrite):
        raise UserError(f"{out} exists; pass --resume to continue it or --overwrite to replace it")
    return spec, out


def _checked_options(args, spec, out: Path, batch_size):
    """Before the closed loop is loaded or anything built: the output path, a live writer and
    the grid's size against the memory cap (run_sweep checks them again, and the rest). Returns
    the sweep's ``Options``."""
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import probe_writer
    from hafc_jax.sweep import Options, budget
    from hafc_jax.sweep.grid import expand

    budget.check_writable(out)
    live = probe_writer(out) if out.exists() else None
    if live is not None:  # refused at once, not after the build (run_sweep's lock decides)
        raise UserError(
            f"{out} is being written by a running sweep ({live.describe()}); nothing was "
            "changed. Wait for it to finish or stop it first"
        )
    cap = budget.memory_cap(args.memory_cap)
    file_cap = budget.file_cap(out, args.max_file_size)
    budget.check_grid_size(expand(spec).shape, cap)
    budget.check_horizon_overrides(spec.overrides)
    return Options(
        batch_size=batch_size,
        resume=args.resume,
        overwrite=args.overwrite,
        progress=not args.no_progress,
        memory_cap=cap,
        file_cap=file_cap,
    )


def _engine(args, spec):
    """The closed-loop engine of the spec's config and the config's path (a config that cannot
    be built is one line)."""
    from hafc_jax.cli.errors import UserError
    from hafc_jax.sweep import Engine
    from hafc_jax.sweep.backend import closed_loop_backend, metric_names, prepare

    try:
        config, params, sim, base = closed_loop_backend(spec, args.spec)
    except (OverflowError, ArithmeticError) as exc:  # e.g. a horizon of inf steps
        raise UserError(f"config: {' '.join(str(exc).split())}") from None
    engine = Engine(
        config=config,
        base_params=params,
        simulate_batch=sim,
        prepare=prepare(config),
        metric_names=metric_names(spec),
    )
    return engine, base


def _print_report(out: Path, report) -> None:
    """The sweep's one line (and a recovered file's note on stderr)."""
    if report.recovered:
        print(
            f"hafc sweep: {out} was left open by a writer that was killed ({report.recovered}); "
            "its flags were cleared and the sweep resumed",
            file=sys.stderr,
        )
    rate = report.combos_per_s
    rate_txt = f"{rate:.1f} combos/s after compile" if rate == rate else "one chunk"
    print(
        f"{out}: {report.n_run} combinations run ({report.n_already_done} already done) of "
        f"{report.n_total} in {report.seconds:.1f} s ({rate_txt}; batch {report.batch_size}, "
        f"first chunk with compile {report.first_chunk_seconds:.1f} s)"
    )


def _print_robust(out: Path) -> None:
    """The scenario set's summary (cli/_robust.py) after a sweep with [scenarios]."""
    from hafc_jax.cli._robust import robust_lines
    from hafc_jax.io import Results
    from hafc_jax.sweep.robust import file_layout

    with Results(out) as res:
        layout = file_layout(res)
        if layout is not None:
            print("\n".join(robust_lines(res, layout)))
