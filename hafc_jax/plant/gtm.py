"""The nonlinear GTM T2 as a Plant (see base.py): state = GTMState, throttle held at trim."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import jax.numpy as jnp
from jax import Array

from ..aircraft import Controls, GTMModel, GTMState, Trim, air_data, state_derivative
from .base import Measurement
from .numbers import (
    ConditionNumbers,
    ControllerModel,
    controller_model,
    gtm_condition,
    gtm_condition_traced,
    rate_form,
    where,
)


class GTMPlantParams(NamedTuple):
    """Numbers of the GTM plant (a pytree: vmap can batch any leaf, e.g. damage_case)."""

    gtm: GTMModel
    damage_case: Array  # int32 0..6
    initial_state: GTMState  # usually the trim state
    speed_trim: Array  # V0, ft/s
    alpha_trim: Array  # rad
    beta_trim: Array  # rad
    throttle_pct: Array  # (2,) held at the trim


def gtm_plant_params(gtm: GTMModel, tr: Trim, damage_case: Array | None = None) -> GTMPlantParams:
    """Plant params starting at the trim ``tr``; damage_case defaults to the trim's case."""
    k = tr.damage_case if damage_case is None else damage_case
    return GTMPlantParams(
        gtm=gtm,
        damage_case=jnp.asarray(k, dtype=jnp.int32),
        initial_state=tr.state,
        speed_trim=tr.tas,
        alpha_trim=tr.alpha,
        beta_trim=tr.beta,
        throttle_pct=tr.controls.throttle_pct,
    )


@dataclass(frozen=True)
class GTMPlant:
    """Static under jit; pure methods, numbers in GTMPlantParams."""

    # the conditions it is trimmed at: the key of their memo (closed_loop._numbers)
    condition_kind: ClassVar[str] = "gtm"
    # what a config may ask of it (closed_loop/_config.py reads these, never the plant's name)
    exact_model: ClassVar[bool] = False  # an exact (A1, A2, B): inversion_model = 'true'
    gusts: ClassVar[bool] = True  # Dryden turbulence acts on its aerodynamics
    indirect_basis: ClassVar[str] = "gtm"  # what indirect_basis = 'auto' means for it

    @classmethod
    def of(cls, structure) -> GTMPlant:
        """The plant a closed-loop structure names (nothing of it to read)."""
        return cls()

    def solve_condition(self, eas_kt: float, altitude_ft: float, damage_case: int):
        """Its numbers at a condition, on the host (cached): the GTM's trims."""
        return gtm_condition(eas_kt, altitude_ft, damage_case)

    def traced_condition(self, eas_kt: Array, altitude_ft: Array, damage_case: int):
        """Its numbers with the condition traced (scalars), inside the trace."""
        return gtm_condition_traced(eas_kt, altitude_ft, damage_case)

    def tables(self) -> GTMModel:
        """The aero tables it flies (a shared, unbatched argument of the compiled run)."""
        from ..aircraft import load_gtm

        return load_gtm()

    def params_and_model(
        self, cn: ConditionNumbers, damage_case: Array, onset_s: Array, tables: GTMModel
    ) -> tuple[GTMPlantParams, ControllerModel]:
        """Its pytree and the controller's model for one run (traced): started in the damaged
        trim, or in the nominal one when the damage comes on later (``onset_s > 0``); the
        indirect truth is the linearisations' increment, nan when the run starts nominal."""
        later = onset_s > 0
        start = where(later, cn.nominal, cn.damaged)
        pp = GTMPlantParams(
            gtm=tables, damage_case=jnp.asarray(damage_case, jnp.int32),
            initial_state=start.state, speed_trim=start.tas, alpha_trim=start.alpha,
            beta_trim=start.beta, throttle_pct=start.throttle_pct,
        )  # fmt: skip
        model = controller_model(cn, start, jnp.full((3, 9), jnp.nan))
        A1d, A2d, Bd = rate_form(cn.A_damaged, cn.B_damaged)
        inc = jnp.concatenate([A1d - model.A1s, A2d - model.A2s, Bd - model.Bs], axis=1)
        return pp, model._replace(truth=jnp.where(later, jnp.nan, inc))

    def init(self, params: GTMPlantParams) -> GTMState:
        return params.initial_state

    def damage_level(self, damage_case: Array, onset_reached: Array) -> Array:
        """The aircraft's damage switch: on after the onset (case 0 has no damage anyway)."""
        return onset_reached

    def rates(self, d_state: GTMState) -> Array:
        """The angular-acceleration part of a derivative."""
        return d_state.pqr

    def true_model(self, params, damage_on):
        raise ValueError(
            "the nonlinear GTM has no exact (A1, A2, B): inversion_model = 'true' "
            "needs plant = 'linear'"
        )

    def indirect_truth(self, params, model, damage_on) -> tuple[Array, Array]:
        """The GTM's linearised increments (damaged minus nominal trim, rate form), valid when
        the run started in its damaged trim (model.truth finite) and the damage is not nil."""
        truth = model.truth
        valid = jnp.all(jnp.isfinite(truth)) & (jnp.sum(jnp.nan_to_num(truth) ** 2) > 0)
        return jnp.nan_to_num(truth), valid

    def derivative(
        self,
        params: GTMPlantParams,
        state: GTMState,
        surfaces: Array,
        damage_on: Array,
        gust: Array | None = None,
    ) -> GTMState:
        """``gust``: [u_g, v_g, w_g, p_g] of the air mass (turbulence), None for still air."""
        controls = Controls(surfaces, params.throttle_pct)
        return state_derivative(params.gtm, state, controls, params.damage_case, damage_on, gust)

    def sense(self, params: GTMPlantParams, state: GTMState) -> Measurement:
        """The measurement without the true angular acceleration (``omega_dot`` is nan): air
        data only, no aerodynamic evaluation. The closed loop uses this one and takes omega_dot,
        where it needs it, from the plant derivative it computes anyway."""
        air = air_data(state)
        x = jnp.stack(
            [air.V - params.speed_trim, air.alpha - params.alpha_trim, air.beta - params.beta_trim]
        )
        return Measurement(
            omega=state.pqr,
            x=x,
            V=air.V,
            alpha=air.alpha,
            beta=air.beta,
            rho=air.rho,
            theta=state.euler[1],
            phi=state.euler[0],
            uvw=state.uvw,
            throttle=jnp.mean(params.throttle_pct) / 100.0,
            omega_dot=jnp.full(3, jnp.nan),
        )

    def measure(
        self, params: GTMPlantParams, state: GTMState, surfaces: Array, damage_on: Array
    ) -> Measurement:
        """``sense`` plus the true angular acceleration (one more aerodynamic evaluation)."""
        xdot = self.derivative(params, state, surfaces, damage_on)
        return self.sense(params, state)._replace(omega_dot=xdot.pqr)
