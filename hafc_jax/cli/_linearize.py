"""``hafc linearize``: trim the GTM T2 and print (or export) its linear models.

Defaults: the study point of configs/gtm_damaged_wing.toml (damage case 4, 100 kt EAS,
1000 ft). ``--format json``: the condition, ``trim`` (``alpha_deg``, ``elevator_deg``,
``aileron_deg``, ``rudder_deg``, ``throttle_pct``, ``tas_kt``, ``beta_deg``, ``phi_deg``,
``theta_deg``, ``residual_max``), and the blocks ``longitudinal`` (states V ft/s, alpha rad,
q rad/s, theta rad; input elevator per degree, as NASA's linmodel), ``lateral`` (states beta
rad, p, r rad/s, phi rad; inputs aileron, rudder per degree) and ``full`` (the 8 states
[V a b p q r phi theta]; inputs per rad), each ``{"states", "inputs", "outputs", "units", "A",
"B", "C", "D"}`` (outputs = states: C = I, D = 0); ``rate_form`` (Eq. (1): ``A1`` = d
omega_dot/d omega, 1/s; ``A2`` = d omega_dot/d [dV ft/s, dalpha rad, dbeta rad]; ``B`` = d
omega_dot/d [aileron, elevator, rudder] per rad, with ``units``). ``--format mat``: the same as
a MATLAB file (``hafc_jax.export.write_mat``, needs scipy); ``--format python-control``: the
blocks as python-control ``StateSpace`` objects (``hafc_jax.export.statespace``).
"""

from __future__ import annotations

import argparse
import json
import math

TROPOPAUSE_FT = 36089.0
FORMATS = ("text", "json", "mat", "python-control")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "linearize",
        help="trim the GTM T2 and print or export its linear models",
        description="Trim the GTM T2 straight and level (zero sideslip, bank free, as NASA's "
        "trimgtm) and linearise it with jax.jacfwd. Defaults: the study point (damage case 4, "
        "100 kt EAS, 1000 ft; configs/gtm_damaged_wing.toml).",
    )
    p.add_argument(
        "--damage", type=int, default=4, help="damage case 0 (nominal) .. 6 (default: 4)"
    )
    p.add_argument(
        "--eas-kt", type=float, default=100.0, help="equivalent airspeed, kt (default: 100)"
    )
    p.add_argument("--altitude-ft", type=float, default=1000.0, help="altitude, ft (default: 1000)")
    p.add_argument(
        "--format",
        default="text",
        choices=FORMATS,
        help="text (default), json, mat (a MATLAB file, -o; needs scipy) or python-control "
        "(StateSpace objects; needs python-control)",
    )
    p.add_argument("--json", action="store_true", help="the same as --format json")
    p.add_argument(
        "-o",
        "--output",
        default=None,
        help="with --format mat: the file (default: out/linearize_case<D>_<EAS>kt_<ALT>ft.mat)",
    )
    p.set_defaults(func=run)


def _check(args) -> None:
    from ..parameters import DAMAGE_CASE_TEXT, DAMAGE_CASES
    from .errors import UserError

    if args.damage not in DAMAGE_CASES:
        raise UserError(f"--damage: {DAMAGE_CASE_TEXT}, got {args.damage}")
    if not (math.isfinite(args.eas_kt) and args.eas_kt > 0):
        raise UserError(f"--eas-kt must be a positive speed, got {args.eas_kt}")
    if not (math.isfinite(args.altitude_ft) and 0 <= args.altitude_ft <= TROPOPAUSE_FT):
        raise UserError(f"--altitude-ft must be 0 .. {TROPOPAUSE_FT:g} ft, got {args.altitude_ft}")


def linearize_report(damage: int, eas_kt: float, altitude_ft: float) -> dict:
    """Trim, check it, linearise; the report as plain Python numbers. Raises UserError."""
    import numpy as np

    from ..aircraft import linearize, load_gtm

    gtm = load_gtm()
    tr = _checked_trim(gtm, damage, eas_kt, altitude_ft)
    lin = linearize(gtm, tr)

    def mat(a):
        return np.asarray(a).tolist()

    from ..aircraft.modes import open_loop_modes

    return {
        "damage_case": damage,
        "eas_kt": eas_kt,
        "altitude_ft": altitude_ft,
        "trim": _trim_numbers(tr),
        "modes": open_loop_modes(lin.A, lin.lon_A, lin.lat_A, float(tr.tas)),
        "longitudinal": _block(
            ["V_ftps", "alpha_rad", "q_radps", "theta_rad"], ["elevator_deg"],
            lin.lon_A, lin.lon_B, "deg",
        ),
        "lateral": _block(
            ["beta_rad", "p_radps", "r_radps", "phi_rad"], ["aileron_deg", "rudder_deg"],
            lin.lat_A, lin.lat_B, "deg",
        ),
        "full": _block(
            ["V_ftps", "alpha_rad", "beta_rad", "p_radps", "q_radps", "r_radps", "phi_rad",
             "theta_rad"],
            ["aileron_rad", "elevator_rad", "rudder_rad"], lin.A, lin.B, "rad",
        ),
        "rate_form": {
            "equation": "omega_dot = A1 omega + A2 x + B delta (Eq. (1))",
            "rates": ["p_radps", "q_radps", "r_radps"],
            "x": ["dV_ftps", "dalpha_rad", "dbeta_rad"],
            "inputs": ["aileron_rad", "elevator_rad", "rudder_rad"],
            "units": {"A1": "1/s", "A2": "rad/s^2 per [ft/s, rad, rad]",
                      "B": "rad/s^2 per rad of surface"},
            "A1": mat(lin.A1),
            "A2": mat(lin.A2),
            "B": mat(lin.B_omega),
        },
    }  # fmt: skip


STATE_UNITS = {"V": "ft/s", "alpha": "rad", "beta": "rad", "p": "rad/s", "q": "rad/s",
               "r": "rad/s", "phi": "rad", "theta": "rad"}  # fmt: skip


def _checked_trim(gtm, damage: int, eas_kt: float, altitude_ft: float):
    """The trim, refused in one line (UserError) where it does not converge or its surfaces or
    throttle are outside their limits."""
    import numpy as np

    from ..aircraft import default_actuator_params, trim
    from .errors import UserError

    tr = trim(gtm, eas_kt, altitude_ft, damage)
    residual = float(np.max(np.abs(np.asarray(tr.residual))))
    surfaces = np.asarray(tr.controls.surfaces)
    throttle = float(np.asarray(tr.controls.throttle_pct)[0])
    where = f"damage case {damage} at {eas_kt:g} kt EAS, {altitude_ft:g} ft"
    if not bool(tr.converged):
        raise UserError(f"{where} does not trim (residual {residual:.2e})")
    act = default_actuator_params()
    lo, hi = np.asarray(act.lower), np.asarray(act.upper)
    names = ("aileron", "elevator", "rudder")
    for i, name in enumerate(names):
        if not lo[i] <= surfaces[i] <= hi[i]:
            raise UserError(
                f"{where} does not trim within limits: {name} {np.rad2deg(surfaces[i]):.2f} deg "
                f"outside {np.rad2deg(lo[i]):g}..{np.rad2deg(hi[i]):g} deg"
            )
    if not 0.0 <= throttle <= 100.0:
        raise UserError(f"{where} does not trim within limits: throttle {throttle:.1f}%")
    return tr


def _trim_numbers(tr) -> dict:
    """The trim's angles (deg), throttle, true airspeed and largest residual."""
    import numpy as np

    from ..aircraft import KT_TO_FPS

    surfaces = np.asarray(tr.controls.surfaces)
    return {
        "alpha_deg": float(np.rad2deg(tr.alpha)),
        "elevator_deg": float(np.rad2deg(surfaces[1])),
        "aileron_deg": float(np.rad2deg(surfaces[0])),
        "rudder_deg": float(np.rad2deg(surfaces[2])),
        "throttle_pct": float(np.asarray(tr.controls.throttle_pct)[0]),
        "tas_kt": float(tr.tas) / KT_TO_FPS,
        "beta_deg": float(np.rad2deg(tr.beta)),
        "phi_deg": float(np.rad2deg(tr.phi)),
        "theta_deg": float(np.rad2deg(tr.theta)),
        "residual_max": float(np.max(np.abs(np.asarray(tr.residual)))),
    }


def _block(states, inputs, A, B, input_unit) -> dict:
    """One state-space block of the report (C the identity, D zero), with its units."""
    import numpy as np

    n, m = np.asarray(A).shape[0], np.asarray(B).shape[1]
    return {
        "states": list(states),
        "inputs": list(inputs),
        "outputs": list(states),
        "units": {
            "states": [STATE_UNITS[s.split("_")[0]] for s in states],
            "inputs": input_unit,
            "A": "d(state dot)/d(state), 1/s per the state units",
            "B": f"d(state dot)/d(input), per {input_unit} of surface",
        },
        "A": np.asarray(A).tolist(),
        "B": np.asarray(B).tolist(),
        "C": np.eye(n).tolist(),
        "D": np.zeros((n, m)).tolist(),
    }


def _print_text(rep: dict) -> None:
    import numpy as np

    t = rep["trim"]
    print(
        f"GTM T2, damage case {rep['damage_case']}, {rep['eas_kt']:g} kt EAS, "
        f"{rep['altitude_ft']:g} ft"
    )
    print(
        f"trim: TAS {t['tas_kt']:.3f} kt  alpha {t['alpha_deg']:.4f} deg  "
        f"phi {t['phi_deg']:.4f} deg  elevator {t['elevator_deg']:.4f}  "
        f"aileron {t['aileron_deg']:.4f}  rudder {t['rudder_deg']:.4f} deg  "
        f"throttle {t['throttle_pct']:.2f}%  (residual {t['residual_max']:.1e})"
    )
    print("\nopen-loop modes (full 8-state A; docs/aircraft.md):")
    print(f"  {'mode':<24} {'eigenvalue, 1/s':>22} {'freq, rad/s':>11} {'damping':>8} "
          f"{'time const, s':>13} {'lon share':>9}")  # fmt: skip
    for m in rep["modes"]:
        re, im = m["eigenvalue"]
        ev = f"{re:.4f} +/- {im:.4f}j" if m["oscillatory"] else f"{re:.4f}"
        print(f"  {m['name']:<24} {ev:>22} {m['frequency_radps']:>11.4f} {m['damping']:>8.4f} "
              f"{m['time_constant_s']:>13.4g} {m['longitudinal_share']:>9.2f}")  # fmt: skip
    with np.printoptions(precision=5, suppress=True, linewidth=120):
        for key in ("longitudinal", "lateral"):
            b = rep[key]
            print(f"\n{key}: x = {b['states']}, u = {b['inputs']} (B per degree); y = x")
            for name in ("A", "B", "C", "D"):
                print(f"{name} =\n{np.array(b[name])}")
        rf = rep["rate_form"]
        print(f"\nrate form, {rf['equation']}, per rad:")
        print(f"  omega = {rf['rates']}, x = {rf['x']}, delta = {rf['inputs']}")
        for name in ("A1", "A2", "B"):
            print(f"{name} ({rf['units'][name]}) =\n{np.array(rf[name])}")


def default_mat_path(args) -> str:
    return f"out/linearize_case{args.damage}_{args.eas_kt:g}kt_{args.altitude_ft:g}ft.mat"


def run(args: argparse.Namespace) -> int:
    from .errors import UserError

    fmt = "json" if args.json else args.format
    if args.output and fmt != "mat":
        raise UserError("-o goes with --format mat")
    _check(args)
    if fmt in ("mat", "python-control"):  # the optional package before the trim
        from ..export import ExportError, _control, _scipy_io

        try:
            _scipy_io() if fmt == "mat" else _control()
        except ExportError as exc:
            raise UserError(str(exc)) from None
    rep = linearize_report(args.damage, args.eas_kt, args.altitude_ft)
    if fmt == "json":
        print(json.dumps(rep, indent=1))
    elif fmt == "mat":
        from pathlib import Path

        from ..export import write_mat
        from ..plotting import OutputPathError, check_output_dir

        out = Path(args.output or default_mat_path(args))
        try:
            check_output_dir(out.parent)
        except OutputPathError as exc:
            raise UserError(f"-o: {exc}") from None
        out.parent.mkdir(exist_ok=True)
        print(write_mat(out, rep))
    elif fmt == "python-control":
        from ..export import statespace

        for block in ("longitudinal", "lateral"):
            print(f"# {block}\n{statespace(rep, block)}\n")
    else:
        _print_text(rep)
    return 0
