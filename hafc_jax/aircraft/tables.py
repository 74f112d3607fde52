"""The vendored NASA GTM T2 data as a pytree of float64 arrays (loaded once per process).

``load_gtm()`` reads ``hafc_jax/data/gtm_t2/aero_tables.npz`` and ``airframe.json`` and returns a
:class:`GTMModel`. The damage tables are re-laid with the damage case as the *leading* axis and a
neutral row prepended for case 0 (zero increments, unit scaling), so that a traced integer
``damage_case`` in 0..6 indexes them directly.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
from jax import Array

from ..host_arrays import device_array as _device
from .interp import Table

DATA_DIR = Path(__file__).resolve().parent.parent / "data" / "gtm_t2"
N_DAMAGE_CASES = 6  # NASA's cases 1..6; case 0 is the undamaged aircraft

# Control-surface segments, in the order of GTMModel.surfaces_alive's last axis.
SURFACE_SEGMENTS = (
    "aileron_left",
    "aileron_right",
    "rudder_upper",
    "rudder_lower",
    "elevator_left_outboard",
    "elevator_left_inboard",
    "elevator_right_inboard",
    "elevator_right_outboard",
    "stabilizer",
)


class AeroTables(NamedTuple):
    """NASA's aero database (breakpoints in degrees / non-dimensional rates)."""

    basic: Table  # C6_bas(alpha, beta) -> 6
    aileron: Table  # dC6_ail(alpha, beta, ail) -> 6, right aileron
    rudder: Table  # dC6_rud(alpha, beta, rud <= 0) -> 6
    elevator: Table  # dC3_ele(alpha, beta, stab, elev) -> [CX, CZ, Cm]
    roll_rate: Table  # dC3_p(alpha, p_hat) -> [CY, Cl, Cn]
    pitch_rate: Table  # dC3_q(alpha, q_hat) -> [CX, CZ, Cm]
    yaw_rate: Table  # dC3_r(alpha, r_hat) -> [CY, Cl, Cn]
    damage_basic: Table  # data (7, n_alpha, n_beta, 6): dC6_damage.bas per case
    damage_rate_scale: Table  # data (7, n_alpha, 3, 6): ddscale per case, rates p q r
    damage_rate_increment: Table  # data (7, n_alpha, 3, 6): ddinc per case


class Airframe(NamedTuple):
    wing_area: Array  # ft^2
    chord: Array  # ft, mean aerodynamic chord
    span: Array  # ft
    moment_reference: Array  # (3,) ft, 25% MAC
    engine_position: Array  # (2, 3) ft, [left, right]
    engine_angles: Array  # (2, 3) rad, NASA's three angular offsets per engine
    ram_drag_coef: Array


class MassTable(NamedTuple):
    """Mass properties of cases 0..6 stacked on the leading axis (7, ...)."""

    weight: Array  # (7,) lbf
    cg: Array  # (7, 3) ft
    inertia: Array  # (7, 3, 3) slug ft^2, about the CG
    surfaces_alive: Array  # (7, 9) 1.0 present, 0.0 removed (SURFACE_SEGMENTS order)


class GTMModel(NamedTuple):
    aero: AeroTables
    airframe: Airframe
    mass: MassTable


# NASA's fuel-model constants at zero fuel burn (Ixx, Iyy, Izz), slug ft^2 (README).
FUEL_INERTIA = (0.001077, 0.002102, 0.001302)


def _inertia_matrix(ixx, iyy, izz, ixz, iyz, ixy) -> np.ndarray:
    return np.array([[ixx, -ixy, -ixz], [-ixy, iyy, -iyz], [-ixz, -iyz, izz]])


def _mass_table(frame: dict) -> MassTable:
    w0 = frame["weight_lbf"]
    cg0 = np.asarray(frame["cg_ft"])
    i0 = frame["inertia_slug_ft2"]
    base = np.array([i0["Ixx"], i0["Iyy"], i0["Izz"], i0["Ixz"], i0["Iyz"], i0["Ixy"]])
    base[:3] += FUEL_INERTIA
    weights, cgs, inertias, alive = [w0], [cg0], [_inertia_matrix(*base)], [np.ones(9)]
    for k in range(1, N_DAMAGE_CASES + 1):
        case = frame["damage_cases"][str(k)]
        w = w0 + case["dweight_lbf"]
        weights.append(w)
        # NASA: the undamaged moment over the damaged weight, plus the case's CG shift.
        cgs.append(w0 * cg0 / w + np.asarray(case["dcg_ft"]))
        d_inertia = np.asarray(case["dinertia_Ixx_Iyy_Izz_Ixz_Iyz_Ixy"])
        inertias.append(_inertia_matrix(*(base + d_inertia)))
        mask = np.ones(9)
        for name in case["surfaces_removed"]:
            if name in SURFACE_SEGMENTS:  # flaps are not modelled (always at 0 deg, no effect)
                mask[SURFACE_SEGMENTS.index(name)] = 0.0
        alive.append(mask)
    return MassTable(
        weight=_device(np.array(weights)),
        cg=_device(np.stack(cgs)),
        inertia=_device(np.stack(inertias)),
        surfaces_alive=_device(np.stack(alive)),
    )


def _table(npz, name: str, *axes: str) -> Table:
    return Table(
        grids=tuple(_device(npz[f"{name}.{a}"], dtype=np.float64) for a in axes),
        data=_device(npz[f"{name}.data"], dtype=np.float64),
    )


def _case_leading(data: np.ndarray, axis: int, neutral: float) -> np.ndarray:
    """Move the damage-case axis to the front and prepend a neutral case-0 slice."""
    moved = np.moveaxis(np.asarray(data, dtype=np.float64), axis, 0)
    return np.concatenate([np.full_like(moved[:1], neutral), moved], axis=0)


# Tables whose lookups share one search per breakpoint vector in aero.py: (table, axis) pairs
# whose breakpoints must be identical (checked on loading, so that new data cannot silently
# break the sharing).
SHARED_BREAKPOINTS = (
    (("C6_bas", "alpha"), ("dC6_ail", "alpha"), ("dC6_rud", "alpha"), ("dC3_ele", "alpha")),
    (("C6_bas", "beta"), ("dC6_ail", "beta"), ("dC6_rud", "beta"), ("dC3_ele", "beta")),
    (("dC3_p", "alpha"), ("dC6_damage.ddinc", "alpha")),
    (("dC6_damage.bas", "alpha"), ("dC6_damage.ddscale", "alpha")),
)


def check_shared_breakpoints(npz) -> None:
    """Raise ValueError if tables that aero.py reads with one shared search differ in their
    breakpoints."""
    for group in SHARED_BREAKPOINTS:
        (name0, axis0), *rest = group
        ref = np.asarray(npz[f"{name0}.{axis0}"])
        for name, axis in rest:
            other = np.asarray(npz[f"{name}.{axis}"])
            if other.shape != ref.shape or not np.array_equal(other, ref):
                raise ValueError(
                    f"aero tables: {name}.{axis} differs from {name0}.{axis0}; aero.py shares one"
                    " breakpoint search between them"
                )


def _aero_tables(npz) -> AeroTables:
    check_shared_breakpoints(npz)
    dmg_alpha = _device(npz["dC6_damage.bas.alpha"])
    return AeroTables(
        basic=_table(npz, "C6_bas", "alpha", "beta"),
        aileron=_table(npz, "dC6_ail", "alpha", "beta", "ail"),
        rudder=_table(npz, "dC6_rud", "alpha", "beta", "rud"),
        elevator=_table(npz, "dC3_ele", "alpha", "beta", "stab", "elev"),
        roll_rate=_table(npz, "dC3_p", "alpha", "phat"),
        pitch_rate=_table(npz, "dC3_q", "alpha", "qhat"),
        yaw_rate=_table(npz, "dC3_r", "alpha", "rhat"),
        damage_basic=Table(
            grids=(dmg_alpha, _device(npz["dC6_damage.bas.beta"])),
            data=_device(_case_leading(npz["dC6_damage.bas.data"], 2, 0.0)),
        ),
        damage_rate_scale=Table(
            grids=(_device(npz["dC6_damage.ddscale.alpha"]),),
            data=_device(_case_leading(npz["dC6_damage.ddscale.data"], 1, 1.0)),
        ),
        damage_rate_increment=Table(
            grids=(_device(npz["dC6_damage.ddinc.alpha"]),),
            data=_device(_case_leading(npz["dC6_damage.ddinc.data"], 1, 0.0)),
        ),
    )


def _airframe(frame: dict) -> Airframe:
    eng = frame["engines"]
    return Airframe(
        wing_area=_device(frame["wing_area_ft2"], dtype=np.float64),
        chord=_device(frame["mean_chord_ft"], dtype=np.float64),
        span=_device(frame["span_ft"], dtype=np.float64),
        moment_reference=_device(frame["moment_reference_ft"], dtype=np.float64),
        engine_position=_device([eng["left_position_ft"], eng["right_position_ft"]]),
        engine_angles=_device(np.deg2rad([eng["left_angles_deg"], eng["right_angles_deg"]])),
        ram_drag_coef=_device(eng["ram_drag_coef"], dtype=np.float64),
    )


@cache
def load_airframe_json() -> dict:
    return json.loads((DATA_DIR / "airframe.json").read_text())


@cache
def load_gtm() -> GTMModel:
    """The GTM T2 model (tables, airframe, mass properties of all damage cases). Cached.

    Built as concrete arrays even when first called under a trace (``jax.jit``,
    ``eval_shape``): ``jax.device_put`` there would give tracers, and the cache would keep them
    past their trace (a leaked tracer in the next run)."""
    with jax.ensure_compile_time_eval(), np.load(DATA_DIR / "aero_tables.npz") as npz:
        aero = _aero_tables(npz)
        frame = load_airframe_json()
        return GTMModel(aero=aero, airframe=_airframe(frame), mass=_mass_table(frame))
