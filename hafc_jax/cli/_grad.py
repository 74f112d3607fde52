"""``hafc grad SPEC.toml [--json] [--set key=value ...]``: the objective and its gradient.

At the tune spec's starting points, those ``hafc tune`` starts from (the best points of its
``scan`` where the spec has one, else ``[tune.parameters]``' ``start`` lists or its random
starts): the objective, the constrained quantities, and their derivatives with respect to each
tuned parameter in its coordinates (``d/d ln p`` for log parameters), one batched call. With
a ``[scenarios]`` set, every point runs every scenario in that call: each point's values are
the tuner's (the reduced objective, the worst of each other quantity) with their gradients (the
objective's reduced by the weights, each other quantity's at its worst scenario), and its
``scenarios`` list holds every scenario's own.
"""

from __future__ import annotations

import json


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "grad",
        help="print the objective and its gradient at a tune spec's points",
        description="Objective, constrained quantities and their gradient (forward or reverse "
        "mode, chosen by the number of parameters) at the starting points of a tune spec "
        "(docs/tuning.md).",
    )
    p.add_argument("spec", help="tune spec TOML (a [tune] table)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument(
        "--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
        help="override a base-config key (value parsed as TOML); repeatable",
    )  # fmt: skip
    p.set_defaults(func=run)


def load(args):
    from pathlib import Path

    from ..closed_loop import ConfigError, parse_overrides
    from ..tuning.spec import TuneSpecError, load_tune_spec
    from .errors import UserError

    if not Path(args.spec).is_file():
        raise UserError(f"spec file not found: {args.spec}")
    try:
        spec = load_tune_spec(args.spec)
        if args.sets:
            spec = spec.model_copy(
                update={"overrides": {**spec.overrides, **parse_overrides(args.sets)}}
            )
        from ..tuning.tuner import config_of

        config_of(spec)
    except (TuneSpecError, ConfigError) as exc:
        raise UserError(str(exc)) from None
    return spec


def run(args) -> int:
    import numpy as np

    from ..closed_loop import ConfigError
    from ..tuning import closed_loop, evaluate
    from ..tuning.gradient import params_of
    from ..tuning.tuner import config_of, run_rows, scan_starts, scenarios_of, start_points
    from .errors import UserError

    spec = load(args)
    cfg = config_of(spec)
    try:
        scen = scenarios_of(spec, cfg)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    # the points `hafc tune` would start from: the scan's best where the spec has one
    x = scan_starts(spec, scen)[0] if spec.tune.scan else start_points(spec)
    p = params_of(x, spec.coords)
    rows = np.repeat(p, scen.size, 0) if scen else p
    qs = spec.quantities()
    traced = closed_loop.traced_quantities(qs)  # the aircraft loop's margin: its couplings
    over = {**(scen.overrides(len(p)) if scen else {}),
            **{n: rows[:, i] for i, n in enumerate(spec.names)}}  # fmt: skip
    res = evaluate(
        cfg, {n: over[n] for n in spec.names},
        coords=dict(zip(spec.names, spec.coords, strict=True)), quantities=traced,
        objective=spec.objective(), mode=spec.tune.mode,
        base={k: v for k, v in over.items() if k not in spec.names} or None,
    )  # fmt: skip
    v, j = np.asarray(res.values), np.asarray(res.jacobian)
    if traced != qs:  # as the tuner: the margin on the host, its gradient by the chain rule
        v, j = closed_loop.AircraftMargin(cfg, run_rows(cfg, len(rows), over)).assemble(qs, v, j)
    status = np.asarray(res.metrics.status)
    wrt = [f"d/d{'ln ' if c == 'log' else ''}{n}" for n, c in zip(spec.names, spec.coords,
                                                               strict=True)]  # fmt: skip

    def entry(params, st, vals, jac):
        return {
            "params": dict(zip(spec.names, map(float, params), strict=True)), "status": int(st),
            "values": dict(zip(qs, map(float, vals), strict=True)),
            "gradient": {q: dict(zip(wrt, map(float, jac[i]), strict=True))
                         for i, q in enumerate(qs)},
        }  # fmt: skip

    if scen:
        points = _robust_points(spec, scen, p, v, j, status, entry)
    else:
        points = [entry(p[k], status[k], v[k], j[k]) for k in range(v.shape[0])]
    if args.json:
        print(json.dumps({"mode": res.mode, "coords": list(spec.coords), "points": points},
                         indent=2))  # fmt: skip
        return 0
    print(f"mode: {res.mode}")
    if scen:
        print(f"over {scen.size} scenarios: the objective is their {spec.tune.reduce}, each "
              "other quantity the worst (--json: every scenario)")  # fmt: skip
    for pt in points:
        head = ", ".join(f"{n} = {val:.6g}" for n, val in pt["params"].items())
        print(f"{head} (status {pt['status']}):")
        for q, val in pt["values"].items():
            g = "  ".join(f"{w} {d:+.6g}" for w, d in pt["gradient"][q].items())
            print(f"  {q} = {val:.6g}   {g}")
    return 0


def _robust_points(spec, scen, p, v, j, status, entry) -> list[dict]:
    """Per point: the tuner's values over the scenarios with their gradients (module
    docstring), and every scenario's own under ``scenarios``."""
    import numpy as np

    from ..tuning.scenarios import worst_scenarios
    from ..tuning.tuner import reduce_scenarios

    worst, dJ, st, vs, ss, js = reduce_scenarios(spec, scen, v, j, status)
    at = worst_scenarios(spec.quantities(), vs)  # (N, k): each quantity's worst scenario
    out = []
    for k in range(len(p)):
        jac = np.stack([dJ[k]] + [js[k, at[k, i], i] for i in range(1, js.shape[2])])
        pt = entry(p[k], st[k], worst[k], jac)
        pt["scenarios"] = [{"scenario": lb, **entry(p[k], ss[k, s], vs[k, s], js[k, s])}
                           for s, lb in enumerate(scen.labels)]  # fmt: skip
        out.append(pt)
    return out
