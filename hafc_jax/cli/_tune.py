"""``hafc tune SPEC.toml -o OUT.h5``: choose learning rates under stability-margin constraints.

The spec's parameters (log coordinates, bounds), several starts as one batch, constraints by a
trust-region SQP (default) or optax on an augmented Lagrangian (docs/tuning.md); every iterate
streamed to OUT.h5 with a progress bar; the best feasible point is checked by the analysis and
by simulation.
"""

from __future__ import annotations

import json


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "tune",
        help="tune learning rates under margin constraints (SQP or optax)",
        description="Minimise a tune spec's objective over its parameters subject to its "
        "constraints (min predicted delay / phase margin, max HF fraction), streaming the "
        "iterates to HDF5 (docs/tuning.md).",
    )
    p.add_argument("spec", help="tune spec TOML (a [tune] table)")
    p.add_argument("-o", "--output", help="output HDF5 (default: out/<spec name>.tune.h5)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-check", action="store_true", help="skip the check by simulation")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
        help="override a base-config key (value parsed as TOML); repeatable",
    )  # fmt: skip
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from ..io.tune_store import TuneWriter
    from ..tuning.tuner import check, objective_map, tune
    from ._grad import load
    from .main import UserError

    spec = load(args)
    out = Path(args.output or Path("out") / f"{spec.name}.tune.h5")
    if out.exists() and not args.overwrite:
        raise UserError(f"{out} exists (use --overwrite)")
    if not out.parent.is_dir():
        if not out.parent.parent.is_dir():
            raise UserError(f"directory {out.parent.parent} does not exist")
        out.parent.mkdir()
    from ..closed_loop import ConfigError

    with TuneWriter(out, spec, overwrite=args.overwrite) as w:
        try:
            res = tune(spec, store=w, progress=not args.no_progress)
        except ConfigError as exc:  # e.g. verify on a horizon too short for its check
            raise UserError(str(exc)) from None
        best = res["best"]
        w.write_json("best", best)
        summary = {"file": str(out), "best": best, "iterations": res["calls"],
                   "starts": res["starts"]}  # fmt: skip
        if best is not None and not args.no_check:
            summary["check"] = check(spec, best["params"])
            w.write_json("check", summary["check"])
        if spec.tune.map and len(spec.names) == 2:
            w.write_map(objective_map(spec, spec.tune.map))
    if args.json:
        print(json.dumps(summary, indent=2, default=float))
        return 0
    print(out)
    if best is None:
        print("no feasible iterate")
        return 1
    head = ", ".join(f"{n} = {v:.6g}" for n, v in best["params"].items())
    print(f"best feasible: {head}: objective {best['objective']:.6g}")
    for q, v in best["quantities"].items():
        print(f"  {q} = {v:.6g}")
    for k, v in summary.get("check", {}).items():
        print(f"  check {k}: {v}")
    return 0
