"""``hafc tune SPEC.toml -o OUT.h5``: choose learning rates under stability-margin constraints.

The spec's parameters (log coordinates, bounds), several starts as one batch, constraints by a
trust-region SQP (default) or optax on an augmented Lagrangian (docs/tuning.md); every iterate
streamed to OUT.h5 with a progress bar; the best feasible point is checked by the analysis and
by simulation.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path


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


def process_seconds() -> float | None:
    """Seconds since this process started (Linux: its start time in ``/proc/self/stat`` against
    ``/proc/uptime``), or None elsewhere."""
    try:
        start = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19]
        uptime = Path("/proc/uptime").read_text().split()[0]
        return float(uptime) - int(start) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def verify_record(res: dict, spec) -> dict:
    """What ``verify`` did, for the file and the printout: each check by simulation (the
    limit in use, the point checked, whether it held at the constraint's delay) and the
    limits in use at the end against the spec's."""
    rounds = [{"limit": r["limit"], "params": r["params"], "stable": bool(r["stable"]),
               "iteration": r["iteration"], "unstable": list(r.get("unstable", []))}
              for r in res.get("verify_rounds", [])]  # fmt: skip
    return {"rounds": rounds, "limits": dict(res.get("limits", {})),
            "spec_limits": dict(spec.tune.constraints)}  # fmt: skip


def verify_lines(verify: dict) -> list[str]:
    """One line per check by simulation, and one when the limit in use moved."""
    out = []
    for k, r in enumerate(verify.get("rounds", [])):
        point = ", ".join(f"{n} = {v:.6g}" for n, v in r["params"].items())
        held = "stable" if r["stable"] else "NOT stable"
        where = f" (unstable in {', '.join(r['unstable'])})" if r.get("unstable") else ""
        out.append(f"verify {k + 1}: best under a predicted margin >= {r['limit']:.4g} s "
                   f"({point}) is {held} at every delay up to the constraint's in "
                   f"simulation{where}")  # fmt: skip
    for name, lim in verify.get("limits", {}).items():
        was = verify.get("spec_limits", {}).get(name)
        if was is not None and lim != was:
            out.append(
                f"verify: the limit on {name} in use is {lim:.4g} (the spec's {was:g}), "
                "raised where the prediction was optimistic; the answer is under it"
            )
    return out


def run(args) -> int:
    from ..io.tune_store import TuneWriter
    from ..tuning.tuner import needs_horizon
    from ._grad import load
    from .errors import UserError

    spec = load(args)
    from ..closed_loop import ConfigError

    try:  # the checks by simulation need a long enough horizon: said before any work
        needs_horizon(spec, final_check=not args.no_check)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    out, made_dir = _output(args, spec)
    with TuneWriter(out, spec, overwrite=args.overwrite) as w:
        res, scen = _search(w, spec, args, out, made_dir)
        best = res["best"]
        w.write_json("best", best)
        verify = verify_record(res, spec)
        w.write_json("verify", verify)
        summary = {"file": str(out), "best": best, "iterations": res["calls"],
                   "starts": res["starts"]}  # fmt: skip
        _check_and_map(w, spec, args, res, summary, scen)
    if args.json:
        print(json.dumps(summary, indent=2, default=float))
        return 0
    print(out)
    for line in verify_lines(verify):
        print(line)
    return _print_answer(spec, best, scen, summary.get("check", {}))


def _output(args, spec):
    """The tune file's path (refused where it exists without --overwrite, or cannot be
    written) and the folder made for it (None where it was there)."""
    from pathlib import Path

    from ..sweep.budget import BudgetError, check_writable
    from .errors import UserError

    out = Path(args.output or Path("out") / f"{spec.name}.tune.h5")
    if out.exists() and not args.overwrite:
        raise UserError(f"{out} exists (use --overwrite)")
    try:
        check_writable(out)  # a directory, a path under a file, nowhere to write: before mkdir
    except BudgetError as exc:
        raise UserError(str(exc)) from None
    made_dir = None
    if not out.parent.is_dir():
        if not out.parent.parent.is_dir():
            raise UserError(f"directory {out.parent.parent} does not exist")
        out.parent.mkdir()
        made_dir = out.parent
    return out, made_dir


def _search(w, spec, args, out, made_dir):
    """The scenarios (excluded ones named) and the tuner's search, streamed into ``w``; a
    config refused on the way leaves nothing behind (the file, the folder made for it)."""
    from ..closed_loop import ConfigError
    from ..tuning.tuner import scenarios_of, tune
    from .errors import UserError

    try:
        scen = scenarios_of(spec)
        if scen:
            for lb in scen.excluded:
                print(f"hafc tune: scenario {lb} does not trim: left out", file=sys.stderr)
            w.write_json("scenarios", list(scen.labels))
            w.write_json("excluded", list(scen.excluded))
            w.write_json("reduce", spec.tune.reduce)
        res = tune(spec, store=w, progress=not args.no_progress)
        if res.get("verify_note"):
            print(f"hafc tune: {res['verify_note']}", file=sys.stderr)
    except ConfigError as exc:  # e.g. verify on a horizon too short for its check
        w.close()
        out.unlink(missing_ok=True)
        if made_dir is not None:
            made_dir.rmdir()
        raise UserError(str(exc)) from None
    return res, scen


def _check_and_map(w, spec, args, res: dict, summary: dict, scen) -> None:
    """The answer's check by simulation (into ``summary`` and the file), the objective map of
    a two-parameter spec, and the call's timings (the file's last write)."""
    from ..tuning.tuner import check, objective_map

    best = res["best"]
    timings = dict(res["timings"])
    if best is not None and not args.no_check:
        t_check = time.perf_counter()
        summary["check"] = check(spec, best["params"], scen=scen)
        timings["check_s"] = time.perf_counter() - t_check
        w.write_json("check", summary["check"])
    if spec.tune.map and len(spec.names) == 2:
        w.write_map(objective_map(spec, spec.tune.map))
    timings["process_s"] = process_seconds()  # up to the file's last write
    first = timings.pop("first_call_end_perf", None)
    if timings["process_s"] is not None and first is not None:  # since the process started
        timings["first_call_ends_s"] = timings["process_s"] - (time.perf_counter() - first)
    w.write_json("timings", timings)


def _print_answer(spec, best: dict | None, scen, check: dict) -> int:
    """The answer, its quantities, its check and its scenarios; 1 where nothing is feasible."""
    if best is None:
        print("no feasible iterate")
        return 1
    head = ", ".join(f"{n} = {v:.6g}" for n, v in best["params"].items())
    print(f"best feasible: {head}: objective {best['objective']:.6g}")
    worst = " (the worst over the scenarios; objective: their " + spec.tune.reduce + ")"
    if scen:
        print(f"over {scen.size} scenarios{worst}")
    for q, v in best["quantities"].items():
        print(f"  {q} = {v:.6g}")
    chk = dict(check)
    table = chk.pop("scenarios", None)
    for k, v in chk.items():
        print(f"  check {k}: {v}")
    for line in scenario_lines(best.get("scenarios"), table):
        print(line)
    return 0


def scenario_lines(rows: list[dict] | None, checked: list[dict] | None) -> list[str]:
    """The answer at every scenario: one line each (its quantities in the search, and the
    check's bracket and verdict at the constraint's delay where it ran)."""
    if not rows:
        return []
    out = ["per scenario:"]
    for k, r in enumerate(rows):
        vals = ", ".join(f"{q} {v:.4g}" for q, v in r.items() if q not in ("scenario", "status"))
        line = f"  {r['scenario']}: status {r['status']}, {vals}"
        c = (checked or [{}] * len(rows))[k]
        if "bisected_lo_s" in c:
            held = "stable" if c["stable_at_min_delay"] else "NOT stable"
            line += (f"; simulated margin in [{c['bisected_lo_s']:.4g}, {c['bisected_hi_s']:.4g}]"
                     f" s, {held} at the constraint's delay")  # fmt: skip
            if "first_unstable_hi_s" in c:
                line += (f", first unstable scanned delay in [{c['first_unstable_lo_s']:.4g},"
                         f" {c['first_unstable_hi_s']:.4g}] s")  # fmt: skip
                if c["stable_at_min_delay"] and not c["stable_up_to_min_delay"]:
                    line += " (a smaller delay diverges)"
            if c["check_disagrees"]:
                line += " (the bisection disagrees with the scan or the run at the limit)"
        out.append(line)
    return out
