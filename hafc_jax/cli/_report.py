"""``hafc report FILE.h5 [-o FILE.html]``: the interactive HTML report of a sweep, analysed
sweep or tune file (``hafc_jax.explore.report``)."""

from __future__ import annotations

from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "report",
        help="write an interactive HTML report of a results file",
        description="Write one self-contained HTML page (no network needed) of a sweep, analysed "
        "sweep or tune file: a map of any quantity over two chosen grid axes with the others "
        "sliced, the best cell under an adjustable requirement, and a click on a cell for its "
        "values and time histories.",
    )
    p.add_argument("results", help="sweep or tune results HDF5")
    p.add_argument("-o", "--out", help="the HTML file (default: <results stem>_report.html)")
    p.set_defaults(func=run)


def run(args) -> int:
    from hafc_jax.cli.errors import UserError
    from hafc_jax.explore.report import write_report
    from hafc_jax.io import ResultsFileError

    src = Path(args.results)
    if not src.is_file():
        raise UserError(
            f"results file {'is not a regular file' if src.exists() else 'not found'}: {src}"
        )
    out = Path(args.out) if args.out else None
    if out is not None and not out.parent.is_dir():
        raise UserError(f"-o: the folder {out.parent} does not exist")
    try:
        path = write_report(src, out)
    except (ResultsFileError, ValueError) as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"cannot write the report: {' '.join(str(exc).split())}") from None
    size = path.stat().st_size / 1e6
    print(f"wrote {path} ({size:.1f} MB; open it in a browser, no network needed)")
    return 0
