"""The GTM T2's equations of motion: aerodynamics + engines + gravity on the rigid body."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jax import Array

from .aero import aero_force_moment
from .engines import engine_force_moment, engine_gyroscopic_moment
from .mass import mass_properties
from .rigid_body import rigid_body_derivative
from .state import Controls, GTMState, air_data
from .tables import GTMModel


class ForcesMoments(NamedTuple):
    force: Array  # (3,) body axes, lbf, aerodynamic + thrust (no gravity)
    moment: Array  # (3,) about the CG, ft lbf, aerodynamic + thrust + engine gyroscopic


_ROLL = np.array([1.0, 0.0, 0.0])  # the Dryden roll gust acts on p only


def forces_and_moments(
    gtm: GTMModel,
    state: GTMState,
    controls: Controls,
    damage_case: Array,
    damage_on: Array,
    gust: Array | None = None,
) -> ForcesMoments:
    """Forces and moments (body axes); ``gust`` (4,) ``[u_g, v_g, w_g (ft/s), p_g (rad/s)]``
    is the air mass's motion in body axes (``aircraft/turbulence.py``): the aerodynamics see
    the velocity and roll rate relative to it, the engines' gyroscopic moment the inertial
    rates."""
    moving = state
    if gust is not None:
        moving = state._replace(
            uvw=state.uvw - gust[:3],
            pqr=state.pqr - gust[3] * _ROLL,
        )
    air = air_data(moving)
    mp = mass_properties(gtm, damage_case, damage_on)
    fa, ma = aero_force_moment(
        gtm,
        air.alpha,
        air.beta,
        air.V,
        air.qbar,
        moving.pqr,
        controls.surfaces,
        mp.cg,
        damage_case,
        damage_on,
    )
    ft, mt = engine_force_moment(controls.throttle_pct, air.pressure, air.qbar, mp.cg, gtm.airframe)
    mg = engine_gyroscopic_moment(state.pqr, controls.throttle_pct, gtm.airframe)
    return ForcesMoments(fa + ft, ma + mt + mg)


def state_derivative(
    gtm: GTMModel,
    state: GTMState,
    controls: Controls,
    damage_case: Array,
    damage_on: Array,
    gust: Array | None = None,
) -> GTMState:
    """d(state)/dt of the nonlinear GTM T2.

    damage_case: int array 0 (nominal) .. 6 (NASA's cases); damage_on: float in [0, 1], 0 before
    the onset (the undamaged aircraft whatever damage_case says), 1 after; gust: the air mass's
    motion (``forces_and_moments``), None for still air.
    """
    fm = forces_and_moments(gtm, state, controls, damage_case, damage_on, gust)
    mp = mass_properties(gtm, damage_case, damage_on)
    return rigid_body_derivative(state, fm.force, fm.moment, mp)
