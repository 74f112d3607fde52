"""``hafc simulate CONFIG [--set key=value ...] [--json]``: run one closed loop, print metrics."""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="run one closed-loop simulation, print its metrics")
    p.add_argument("config", help="simulation config (TOML), e.g. configs/gtm_damaged_wing.toml")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key (value parsed as TOML); repeatable",
    )
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("--plot", default=None, metavar="OUT.png",
                   help="draw the run's rates (with their references) and surfaces")  # fmt: skip
    p.add_argument("--save", default=None, metavar="OUT.csv",
                   help="write the run's time history as CSV (t, rates, references, surfaces; "
                   "rad/s and rad)")  # fmt: skip
    p.set_defaults(func=run)


HISTORY_COLUMNS = (
    ["t_s"] + [f"omega_{r}_radps" for r in "pqr"] + [f"omega_ref_{r}_radps" for r in "pqr"]
    + [f"{s}_rad" for s in ("aileron", "elevator", "rudder")]
)  # fmt: skip


def _save_history(path, h) -> None:
    import csv

    import numpy as np

    cols = np.column_stack([np.asarray(h.t), np.asarray(h.omega), np.asarray(h.omega_ref),
                            np.asarray(h.surfaces)])  # fmt: skip
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(HISTORY_COLUMNS)
        w.writerows([[repr(float(v)) for v in row] for row in cols])


def _to_python(x):
    import numpy as np

    a = np.asarray(x)
    if a.ndim == 0:
        v = a.item()
        return None if isinstance(v, float) and not np.isfinite(v) else v
    return [_to_python(v) for v in a]


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..closed_loop import (
        ConfigError,
        check_trim,
        default_params,
        load_config,
        parse_overrides,
        simulate,
    )
    from ..sweep.budget import BudgetError, check_horizon_overrides, check_simulation
    from .errors import UserError

    if args.plot is not None:
        from ..plotting import OutputPathError, check_output  # matplotlib: only for a plot

        try:
            check_output(Path(args.plot))  # before anything runs
        except OutputPathError as exc:
            raise UserError(f"--plot: {exc}") from None
    if args.save is not None:
        folder = Path(args.save).parent
        if not folder.is_dir():
            raise UserError(f"--save: the folder {folder} does not exist")
        if Path(args.save).is_dir():
            raise UserError(f"--save: {args.save} is a directory")
    if Path(args.config).exists() and not Path(args.config).is_file():
        raise UserError(f"config {args.config} is not a regular file (a directory?)")
    if not Path(args.config).is_file():
        raise UserError(f"config file not found: {args.config}")
    try:
        overrides = parse_overrides(args.overrides)
        check_horizon_overrides(overrides)
        config = load_config(args.config, overrides, parse_strings=False)
        check_simulation(config)  # the history against the memory cap, before anything runs
        params = default_params(config)
        check_trim(config)  # trim and linearise here: a BuildError (a ConfigError) is a user error
    except (ConfigError, BudgetError) as exc:
        raise UserError(str(exc)) from None
    traj = simulate(config, params)
    metrics = {k: _to_python(v) for k, v in traj.metrics._asdict().items()}
    if args.json:
        print(json.dumps(metrics, indent=2))
    else:
        ise = metrics["ise"]
        print(f"ISE p, q, r [(rad/s)^2 s]: {ise[0]:.6g} {ise[1]:.6g} {ise[2]:.6g}")
        print(f"max |pitch-rate error| [rad/s]: {metrics['max_abs_error'][1]:.6g}")
        print(f"status: {metrics['status']} (0 ok, 1 diverged, 2 non-finite)")
        for k, v in metrics.items():
            if k not in ("ise", "status"):
                print(f"{k}: {v}")
    h = traj.history
    if args.save:
        _save_history(args.save, h)
        print(f"wrote {args.save}", file=sys.stderr if args.json else sys.stdout)
    if args.plot:
        import numpy as np

        from ..plotting import save
        from ..plotting.time_history import run_history

        sets = ", ".join(args.overrides)
        title = Path(args.config).name + (f" ({sets})" if sets else "")
        fig = run_history(np.asarray(h.t), np.asarray(h.omega), np.asarray(h.omega_ref),
                          np.asarray(h.surfaces), title=title)  # fmt: skip
        save(fig, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr if args.json else sys.stdout)
    return 0
