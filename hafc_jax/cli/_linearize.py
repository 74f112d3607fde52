"""``hafc linearize``: trim the GTM T2 and print NASA-form linear models.

JSON output: the trim (``alpha_deg``, ``elevator_deg``, ``aileron_deg``, ``rudder_deg``,
``throttle_pct``, ``tas_kt``, plus ``beta_deg``, ``phi_deg``, ``theta_deg``, ``residual_max``),
both at the top level and under ``"trim"``; ``longitudinal`` (states V ft/s, alpha rad, q rad/s,
theta rad; input elevator per degree) and ``lateral`` (states beta rad, p, r rad/s, phi rad;
inputs aileron, rudder per degree), each ``{"states", "inputs", "A", "B"}`` with B a matrix
(one column per input); and ``rate_form`` {A1, A2, B} of Eq. (1) per rad.
"""

from __future__ import annotations

import argparse
import json
import math

TROPOPAUSE_FT = 36089.0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "linearize",
        help="trim the GTM T2 and print its linear models",
        description="Trim the GTM T2 straight and level (zero sideslip, bank free, as NASA's "
        "trimgtm) and linearise it with jax.jacfwd.",
    )
    p.add_argument("--damage", type=int, default=0, help="damage case 0 (nominal) .. 6")
    p.add_argument("--eas-kt", type=float, default=75.0, help="equivalent airspeed, kt")
    p.add_argument("--altitude-ft", type=float, default=300.0, help="altitude, ft")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def _check(args) -> None:
    from ..parameters import DAMAGE_CASE_TEXT, DAMAGE_CASES
    from .main import UserError

    if args.damage not in DAMAGE_CASES:
        raise UserError(f"--damage: {DAMAGE_CASE_TEXT}, got {args.damage}")
    if not (math.isfinite(args.eas_kt) and args.eas_kt > 0):
        raise UserError(f"--eas-kt must be a positive speed, got {args.eas_kt}")
    if not (math.isfinite(args.altitude_ft) and 0 <= args.altitude_ft <= TROPOPAUSE_FT):
        raise UserError(f"--altitude-ft must be 0 .. {TROPOPAUSE_FT:g} ft, got {args.altitude_ft}")


def linearize_report(damage: int, eas_kt: float, altitude_ft: float) -> dict:
    """Trim, check it, linearise; the report as plain Python numbers. Raises UserError."""
    import numpy as np

    from ..aircraft import KT_TO_FPS, default_actuator_params, linearize, load_gtm, trim
    from .main import UserError

    gtm = load_gtm()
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
    lin = linearize(gtm, tr)

    def mat(a):
        return np.asarray(a).tolist()

    trim_out = {
        "alpha_deg": float(np.rad2deg(tr.alpha)),
        "elevator_deg": float(np.rad2deg(surfaces[1])),
        "aileron_deg": float(np.rad2deg(surfaces[0])),
        "rudder_deg": float(np.rad2deg(surfaces[2])),
        "throttle_pct": throttle,
        "tas_kt": float(tr.tas) / KT_TO_FPS,
        "beta_deg": float(np.rad2deg(tr.beta)),
        "phi_deg": float(np.rad2deg(tr.phi)),
        "theta_deg": float(np.rad2deg(tr.theta)),
        "residual_max": residual,
    }
    return {
        "damage_case": damage,
        "eas_kt": eas_kt,
        "altitude_ft": altitude_ft,
        **trim_out,
        "trim": trim_out,
        "longitudinal": {
            "states": ["V_ftps", "alpha_rad", "q_radps", "theta_rad"],
            "inputs": ["elevator_deg"],
            "A": mat(lin.lon_A),
            "B": mat(lin.lon_B),
        },
        "lateral": {
            "states": ["beta_rad", "p_radps", "r_radps", "phi_rad"],
            "inputs": ["aileron_deg", "rudder_deg"],
            "A": mat(lin.lat_A),
            "B": mat(lin.lat_B),
        },
        "rate_form": {"A1": mat(lin.A1), "A2": mat(lin.A2), "B": mat(lin.B_omega)},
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
    with np.printoptions(precision=5, suppress=True, linewidth=120):
        for key in ("longitudinal", "lateral"):
            block = rep[key]
            print(f"\n{key}: states {block['states']}, inputs {block['inputs']}")
            print("A =\n", np.array(block["A"]))
            print("B =\n", np.array(block["B"]))


def run(args: argparse.Namespace) -> int:
    _check(args)
    rep = linearize_report(args.damage, args.eas_kt, args.altitude_ft)
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        _print_text(rep)
    return 0
