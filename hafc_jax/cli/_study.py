"""``hafc study prediction|claims|robust|laws|aircraft|turbulence|tuning``: the studies behind
the README's numbers.

- ``hafc study prediction [--plant linear|gtm] [--gains soft|study] [--quick] [--out DIR]``:
  the prediction-vs-simulation study (``hafc_jax.studies.prediction``; docs/analysis.md): the
  predicted delay margin and adaptive-pair frequency against a batched bisection of the
  destabilising delay and the simulated signal. Writes ``DIR/analysis_prediction*.{json,png}``;
  the JSON's ``run`` records the run length, step, plant and grid the numbers came from.
- ``hafc study claims [--results-dir out/paper] [--out DIR]``: the paper's claims C1-C6
  (``hafc_jax.sweep.claims``) judged from the sweep files ``hafc paper`` wrote, each verdict
  with the run length and grid it came from; runs shorter than the length the claims are
  checked at give "not checked at this length".
- ``hafc study robust [--spec S] [--results F] [--min-delay-margin 0.05] [--out DIR]``: the
  single-case design against the robust design over damage cases and speeds
  (``hafc_jax.studies.robust``; docs/study.md).
- ``hafc study laws [--quick] [--laws a,b] [--out DIR]``: every law with a bounded linear
  analysis tuned for the same twelve scenarios under the same verified margin requirement, and
  the single-case design against the robust one (``hafc_jax.studies.laws``; docs/study.md).
- ``hafc study aircraft [--quick] [--out DIR]``: the paper's and the aircraft's predicted delay
  margins against simulation over damage cases 0-6 x 80, 100, 130 kt
  (``hafc_jax.studies.aircraft_prediction``; docs/analysis.md).
- ``hafc study turbulence [--spec S] [--results F] [--out DIR]``: the direct law's Gamma in
  Dryden turbulence of every intensity (``hafc_jax.studies.turbulence``; docs/study.md).
- ``hafc study tuning [--quick] [--grids 32,48] [--cases ...] [--methods ...] [--out DIR]``: the
  tuner against a brute-force grid on two parameters (``hafc_jax.studies.tuning``;
  docs/tuning.md section 6).
"""

from __future__ import annotations

from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "study",
        help="run a study behind the README's numbers (prediction, claims, robust, laws, "
        "aircraft, turbulence, tuning)",
        description="The studies behind the README's numbers: prediction (predicted vs "
        "simulated delay margins and frequencies), claims (the paper's C1-C6 from the sweep "
        "files of `hafc paper`), robust (the single-case design against the robust one), laws "
        "(every law robust-tuned: the law table), aircraft (both delay-margin predictors "
        "against simulation), turbulence (Gamma in Dryden turbulence) and tuning (the tuner "
        "against a brute-force grid).",
    )
    sub = p.add_subparsers(dest="study", metavar="STUDY")
    _add_prediction(sub)
    _add_claims(sub)
    _add_robust(sub)
    _add_laws(sub)
    _add_aircraft(sub)
    _add_turbulence(sub)
    _add_tuning(sub)
    p.set_defaults(func=lambda args: _usage(p))


def _add_prediction(sub) -> None:
    pr = sub.add_parser(
        "prediction",
        help="predicted vs simulated delay margin and frequency (docs/analysis.md)",
        description="Prediction against simulation (hafc_jax.studies.prediction): about 2 "
        "min on 2 cores for the linear plant, longer on the GTM (--quick: fewer points).",
    )
    pr.add_argument("--plant", choices=("linear", "gtm"), default="linear",
                    help="linear (default) or gtm: the nonlinear GTM study")  # fmt: skip
    pr.add_argument("--gains", choices=("soft", "study", "gtm"), default="soft",
                    help="linear plant: soft, k_p = k_i = 3 (default, the reference run), or "
                    "study, the GTM study's k_p = 12, k_i = 36 (gtm: its older name)")  # fmt: skip
    pr.add_argument("--quick", action="store_true", help="fewer Gammas and iterations")
    pr.add_argument("--iterations", type=int, default=None, help="bisection iterations (gtm)")
    pr.add_argument("--out", default="out/study",
                    help="output folder (default out/study; --out docs/figures rewrites the "
                    "committed figures)")  # fmt: skip
    pr.set_defaults(func=run_prediction)


def _add_claims(sub) -> None:
    cl = sub.add_parser(
        "claims",
        help="the paper's claims C1-C6 from hafc paper's sweep files",
        description="Judge the paper's claims C1-C6 (thresholds in hafc_jax/sweep/claims.py) "
        "from the sweep files in --results-dir; writes claims.md and claims.json to --out.",
    )
    cl.add_argument("--results-dir", default="out/paper", help="sweep files (out/paper)")
    cl.add_argument("--out", default=None, help="where claims.md/.json go (default: print only)")
    cl.add_argument(
        "--min-duration",
        type=float,
        default=None,
        help="shortest run length (s) a verdict is given for (default: the claims' own, "
        "claims.MIN_DURATION_S)",
    )
    cl.set_defaults(func=run_claims)


def _add_robust(sub) -> None:
    rb = sub.add_parser(
        "robust",
        help="the single-case design against the robust design over damage cases and speeds",
        description="Sweep the direct law's Gamma x mu over damage cases 0-6 x 80, 100, 130 kt "
        "(sweeps/robust_direct_scenarios.toml; resumed where its file exists), analyse it, and "
        "compare the design picked in damage case 4 at 100 kt alone with the one picked over "
        "every scenario, under a predicted delay margin requirement (hafc_jax.studies.robust; "
        "about 1 min on 2 cores).",
    )
    rb.add_argument("--spec", default="sweeps/robust_direct_scenarios.toml", help="the sweep")
    rb.add_argument(
        "--results",
        default="out/robust_direct_scenarios.h5",
        help="its results file (the sweep's default output)",
    )
    rb.add_argument("--min-delay-margin", type=float, default=0.05,
                    help="the requirement on plant_delay_margin_s:q, s (default 0.05)")  # fmt: skip
    rb.add_argument("--out", default="out/study", help="where robust_direct.{json,md} go")
    rb.set_defaults(func=run_robust)


def _add_laws(sub) -> None:
    lw = sub.add_parser(
        "laws",
        help="every law robust-tuned for the same scenarios and requirement (the law table)",
        description="Tune each law (direct e-mod, sigma-mod, optimal control modification, "
        "hybrid RLS, Lyapunov indirect) for damage cases 0, 1, 3, 4 x 80, 100, 130 kt under a "
        "predicted delay margin >= 0.05 s on every axis at every scenario, verified by "
        "simulation; and the direct law tuned for case 4 at 100 kt alone, checked on the set "
        "(hafc_jax.studies.laws; about 10 min on 2 cores; --quick: a smoke run).",
    )
    lw.add_argument("--quick", action="store_true", help="a smoke run (6 s, 4 steps)")
    lw.add_argument("--laws", default="", help="comma-separated cases (default: all)")
    lw.add_argument("--out", default="out/study", help="where robust_laws.{json,md} go")
    lw.set_defaults(func=run_laws)


def _add_aircraft(sub) -> None:
    ac = sub.add_parser(
        "aircraft",
        help="both delay-margin predictors against simulation over damage cases 0-6 x 3 speeds",
        description="The main job's design flown in damage cases 0-6 at 80, 100, 130 kt: the "
        "paper's predicted delay margin and the aircraft's linearised closed loop's, against a "
        "batched bisection of the destabilising delay (hafc_jax.studies.aircraft_prediction; "
        "docs/analysis.md; about 3 min on 2 cores; --quick: 3 scenarios, 3 halvings).",
    )
    ac.add_argument("--quick", action="store_true", help="a smoke run")
    ac.add_argument("--out", default="out/study", help="where aircraft_prediction.{json,md} go")
    ac.set_defaults(func=run_aircraft)


def _add_turbulence(sub) -> None:
    tu = sub.add_parser(
        "turbulence",
        help="the direct law's Gamma in Dryden turbulence of every intensity (docs/study.md)",
        description="Sweep the direct law's Gamma x Dryden W20 (0, 15, 30, 45 kt) x 3 seeds "
        "(sweeps/turbulence_gamma.toml; resumed where its file exists) and tabulate the seed "
        "means of ISE, HF and elevator activity (hafc_jax.studies.turbulence; about 1 min).",
    )
    tu.add_argument("--spec", default="sweeps/turbulence_gamma.toml", help="the sweep")
    tu.add_argument("--results", default="out/turbulence_gamma.h5", help="its results file")
    tu.add_argument("--out", default="out/study", help="where turbulence_gamma.{json,md} go")
    tu.set_defaults(func=run_turbulence)


def _add_tuning(sub) -> None:
    tn = sub.add_parser(
        "tuning",
        help="hafc tune against a brute-force grid on two parameters (docs/tuning.md, 6)",
        description="The tuners (SQP with its scan, SQP from one start, the augmented "
        "Lagrangian) against 32 x 32 and 48 x 48 grids for the direct law (Gamma, mu) and the "
        "hybrid RLS law (Gamma, R) on the damaged GTM under a predicted delay margin, with their "
        "costs in forward runs measured in the same process (hafc_jax.studies.tuning; about 11 "
        "min on 2 cores; --quick: an 8 x 8 grid, 8 s runs, 5 steps). The forward batches are "
        "split over the JAX devices, which changes the measured costs: HAFC_JAX_DEVICES=1 for "
        "the documented one-device numbers.",
    )
    tn.add_argument("--quick", action="store_true", help="a smoke run")
    tn.add_argument("--horizon", type=float, default=10.0, help="run length, s")
    tn.add_argument("--steps", type=int, default=25, help="tuner iterations")
    tn.add_argument("--grids", default="32,48", help="grid sizes (the finest is the map)")
    tn.add_argument("--dm", type=float, default=0.05, help="min predicted delay margin, s")
    tn.add_argument("--cases", default="direct,hybrid", help="direct, hybrid or both")
    tn.add_argument("--methods", default="sqp,sqp1,al", help="tuners: sqp, sqp1, al")
    tn.add_argument("--skip-horizon", action="store_true", help="no 10 s / 20 s Gamma scan")
    tn.add_argument("--out", default="out/study", help="where tuning_study.json and figures go")
    tn.add_argument("--tunes", default="out", help="where the tuners' .tune.h5 files go")
    tn.set_defaults(func=run_tuning)


def _usage(p) -> int:
    from hafc_jax.cli.errors import UserError

    raise UserError(
        "name a study: prediction, claims, robust, laws, aircraft, turbulence or tuning (hafc "
        "study --help)"
    )


def _check_out(out) -> None:
    """``--out`` can take the study's files (one line and exit 2 where not)."""
    from hafc_jax.cli.errors import UserError
    from hafc_jax.plotting import OutputPathError, check_output_dir

    try:
        check_output_dir(out)
    except OutputPathError as exc:
        raise UserError(f"--out: {exc}") from None


def run_prediction(args) -> int:
    _check_out(args.out)
    from hafc_jax.studies import prediction

    argv = ["--plant", args.plant, "--gains", args.gains, "--out", args.out]
    if args.quick:
        argv.append("--quick")
    if args.iterations is not None:
        argv += ["--iterations", str(args.iterations)]
    prediction.main(argv)
    return 0


def run_claims(args) -> int:
    from hafc_jax.cli.errors import UserError
    from hafc_jax.io import ResultsFileError
    from hafc_jax.sweep import claims

    d = Path(args.results_dir)
    if not d.is_dir():
        raise UserError(f"--results-dir {d} is not a directory (run `hafc paper` first)")
    minimum = claims.MIN_DURATION_S if args.min_duration is None else args.min_duration
    try:
        table = claims.evaluate(d, min_duration_s=minimum)
    except ResultsFileError as exc:
        raise UserError(str(exc)) from None
    for c in table:
        print(f"{c.id}: {c.verdict}  [{claims._run_text(c) or 'no file'}]")
    if args.out:
        md, js = claims.write(table, args.out)
        print(md)
        print(js)
    return 0


def run_robust(args) -> int:
    from hafc_jax.cli.errors import UserError, main

    out = Path(args.results)
    resume = ["--resume"] if out.exists() else []
    if main(["sweep", args.spec, "-o", str(out), "--no-progress", *resume]) != 0:
        return 2
    if main(["analyze", str(out)]) != 0:
        return 2
    from hafc_jax.studies import robust

    try:
        study = robust.compare(out, min_delay_margin_s=args.min_delay_margin)
    except (ValueError, KeyError) as exc:
        raise UserError(str(exc)) from None
    print(robust.markdown(study))
    for p in robust.write(study, args.out):
        print(f"wrote {p}")
    return 0


def run_laws(args) -> int:
    from hafc_jax.cli.errors import UserError
    from hafc_jax.studies import laws

    cases = tuple(c for c in args.laws.split(",") if c) or tuple(laws.CASES)
    unknown = [c for c in cases if c not in laws.CASES]
    if unknown:
        raise UserError(f"--laws: unknown case {unknown[0]!r} (known: {', '.join(laws.CASES)})")
    _check_out(args.out)
    study = laws.compare(quick=args.quick, cases=cases)
    print(laws.markdown(study))
    for p in laws.write(study, args.out):
        print(f"wrote {p}")
    return 0


def run_aircraft(args) -> int:
    _check_out(args.out)
    from hafc_jax.studies import aircraft_prediction

    paths = aircraft_prediction.main(args.out, quick=args.quick)
    print(paths[1].read_text())
    for p in paths:
        print(f"wrote {p}")
    return 0


def run_turbulence(args) -> int:
    from hafc_jax.cli.main import main

    out = Path(args.results)
    resume = ["--resume"] if out.exists() else []
    if main(["sweep", args.spec, "-o", str(out), "--no-progress", *resume]) != 0:
        return 2
    from hafc_jax.studies import turbulence

    study = turbulence.table(out)
    print(turbulence.markdown(study))
    for p in turbulence.write(study, args.out):
        print(f"wrote {p}")
    return 0


def run_tuning(args) -> int:
    from hafc_jax.cli.errors import UserError
    from hafc_jax.studies import tuning

    cases = tuple(c for c in args.cases.split(",") if c)
    methods = tuple(m for m in args.methods.split(",") if m)
    for what, given, known in (
        ("--cases", cases, tuning.CASES),
        ("--methods", methods, tuning.METHODS),
    ):
        bad = [g for g in given if g not in known]
        if bad or not given:
            why = f"unknown {bad[0]!r}" if bad else "name at least one"
            raise UserError(f"{what}: {why} (known: {', '.join(known)})")
    try:
        grids = tuple(int(g) for g in args.grids.split(","))
    except ValueError:
        raise UserError(f"--grids: comma-separated integers, got {args.grids!r}") from None
    if not grids or min(grids) < 2:
        raise UserError(f"--grids: each size must be >= 2, got {args.grids!r}")
    _check_out(args.out)
    tuning.run_study(args.out, quick=args.quick, horizon=args.horizon, steps=args.steps,
                     grids=grids, dm=args.dm, cases=cases, methods=methods,
                     skip_horizon=args.skip_horizon, tunes_dir=args.tunes)  # fmt: skip
    print(f"wrote {Path(args.out) / 'tuning_study.json'}")
    return 0
