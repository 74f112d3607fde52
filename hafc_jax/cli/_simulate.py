"""``hafc simulate CONFIG [--set key=value ...] [--json]``: run one closed loop, print metrics."""

from __future__ import annotations

import argparse
import json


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
    p.set_defaults(func=run)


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
        build,
        default_params,
        load_config,
        parse_overrides,
        simulate,
    )
    from ..sweep.budget import BudgetError, check_horizon_overrides, check_simulation
    from .main import UserError

    if not Path(args.config).is_file():
        raise UserError(f"config file not found: {args.config}")
    try:
        overrides = parse_overrides(args.overrides)
        check_horizon_overrides(overrides)
        config = load_config(args.config, overrides, parse_strings=False)
        check_simulation(config)  # the history against the memory cap, before anything runs
        params = default_params(config)
        build(config)  # trim and linearise here: a BuildError (a ConfigError) is a user error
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
    return 0
