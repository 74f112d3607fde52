"""The linear rate plant of Eq. (1): a truth model whose matrices are known exactly.

State: the full linearised 8-state deviation model s = [V, alpha, beta, p, q, r, phi, theta]
(ft/s, rad, rad/s) about a straight-and-level trim, s_dot = A s + B (delta - delta_trim). Its
omega rows are exactly Eq. (1): omega_dot = A1 omega + A2 x + B_w delta with x = [dV, da, db].
Damage blends the matrices: A(t) = A_nom + damage_on (A_dam - A_nom) (the same for B), with
damage_on = 0 before onset or for damage_case 0.

Until ``hafc_jax.aircraft.linearize`` is available the matrices are NASA's nominal linear model
at 300 ft, 75 kt EAS (issue 2) and a documented *synthetic* damage perturbation
(``synthetic_damage``); ``from_linear_models`` builds the plant from the aircraft's real
linearisation (nominal and damaged) once it exists.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from .base import Measurement
from .numbers import (
    RATES,
    XSTATES,
    ConditionNumbers,
    ControllerModel,
    TrimPoint,
    controller_model,
    gtm_condition,
    gtm_condition_traced,
    rate_form,
)

LINEAR_MODELS = ("gtm", "nasa_synthetic")

DEG = np.pi / 180.0
# state indices in [V alpha beta p q r phi theta]
IV, IA, IB, IP, IQ, IR, IPHI, ITH = range(8)


class LinearPlantParams(NamedTuple):
    """Explicit numbers of the linear plant (a pytree; batchable)."""

    A_nominal: Array  # (8, 8)
    B_nominal: Array  # (8, 3) per rad
    A_damaged: Array  # (8, 8)
    B_damaged: Array  # (8, 3)
    surfaces_trim: Array  # (3,) rad
    speed_trim: Array  # V0 ft/s
    alpha_trim: Array
    beta_trim: Array
    theta_trim: Array
    phi_trim: Array
    rho: Array  # slug/ft^3
    throttle: Array  # fraction


def nasa_nominal_model() -> tuple[np.ndarray, np.ndarray]:
    """NASA's linmodel at 300 ft, 75 kt EAS (issue 2), assembled into the 8-state form, per rad."""
    lon_A = np.array(
        [
            [-0.07078, -13.83462, 0.17129, -32.17404],
            [-0.00391, -2.36059, 0.94216, 0.0],
            [-0.00957, -39.5362, -3.25284, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    )
    lon_B = np.array([-0.04277, -0.00413, -0.68909, 0.0]) / DEG
    lat_A = np.array(
        [
            [-0.50085, 0.09769, -0.98394, 0.25187],
            [-82.51363, -5.79351, 2.19235, 0.0],
            [26.03283, -0.47877, -1.33727, 0.0],
            [0.0, 1.0, 0.09732, 0.0],
        ]
    )
    lat_B = np.array([[-0.00014, 0.00293], [-0.79739, 0.20388], [-0.04728, -0.39858], [0, 0]])
    lat_B = lat_B / DEG
    lon = [IV, IA, IQ, ITH]
    lat = [IB, IP, IR, IPHI]
    A = np.zeros((8, 8))
    B = np.zeros((8, 3))
    A[np.ix_(lon, lon)] = lon_A
    A[np.ix_(lat, lat)] = lat_A
    B[lon, 1] = lon_B
    B[lat, 0] = lat_B[:, 0]
    B[lat, 2] = lat_B[:, 1]
    return A, B


def synthetic_damage(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A documented stand-in for the 25% left-wing-tip loss (GTM damage case 4).

    - left aileron removed: every aileron derivative halved;
    - roll damping L_p reduced by 25% (less span on one side), yaw-rate roll L_r by 25%;
    - asymmetric lift: rolling moment due to alpha L_alpha = 0.1 M_alpha (the lost tip lift
      rolls the aircraft left as alpha grows) and L_q = 0.05 M_q;
    - coupling from the single aileron into pitch: M_da = 0.1 |L_da,damaged|;
    - the rolling moment also couples into pitch and yaw via the CG shift: M_p = 0.3,
      N_alpha = -0.05 M_alpha;
    - pitch: M_alpha and M_q reduced by 5% and 10% (lift and tail-arm change).
    """
    A = A.copy()
    B = B.copy()
    B[:, 0] *= 0.5
    A[IP, IP] *= 0.75
    A[IP, IR] *= 0.75
    A[IP, IA] = 0.1 * A[IQ, IA]
    A[IP, IQ] = 0.05 * A[IQ, IQ]
    B[IQ, 0] = 0.1 * abs(B[IP, 0])
    A[IQ, IP] = 0.3
    A[IR, IA] = -0.05 * A[IQ, IA]
    A[IQ, IA] *= 0.95
    A[IQ, IQ] *= 0.9
    return A, B


def default_params() -> LinearPlantParams:
    """NASA nominal model + synthetic damage, trim values of the NASA condition (300 ft, 75 kt)."""
    A, B = nasa_nominal_model()
    Ad, Bd = synthetic_damage(A, B)
    V0 = 75.330 * 1.6878099  # TAS kt -> ft/s
    rho = 0.0023769 * (75.0 / 75.330) ** 2  # rho from EAS/TAS
    f = jnp.asarray
    return LinearPlantParams(
        A_nominal=f(A),
        B_nominal=f(B),
        A_damaged=f(Ad),
        B_damaged=f(Bd),
        surfaces_trim=f(np.array([0.0, 0.0953, 0.0]) * DEG),
        speed_trim=f(V0),
        alpha_trim=f(5.5583 * DEG),
        beta_trim=f(0.0),
        theta_trim=f(5.5583 * DEG),
        phi_trim=f(0.0),
        rho=f(rho),
        throttle=f(0.3307),
    )


def from_linear_models(nominal, damaged, trim_values: dict) -> LinearPlantParams:
    """Build from two ``LinearModel``-like objects with ``A`` (8, 8) and ``B`` (8, 3) per rad."""
    f = jnp.asarray
    return LinearPlantParams(
        A_nominal=f(nominal.A),
        B_nominal=f(nominal.B),
        A_damaged=f(damaged.A),
        B_damaged=f(damaged.B),
        **{k: f(v) for k, v in trim_values.items()},
    )


def blend(params: LinearPlantParams, damage_on: Array) -> tuple[Array, Array]:
    """The plant's (A, B) at damage level ``damage_on`` in [0, 1]: its own damage blend."""
    A = params.A_nominal + damage_on * (params.A_damaged - params.A_nominal)
    B = params.B_nominal + damage_on * (params.B_damaged - params.B_nominal)
    return A, B


_blend = blend  # the name before the plant owned its blend (issue 7)


def true_increments(params: LinearPlantParams, damage_on: Array) -> tuple[Array, Array, Array]:
    """(dA1, dA2, dB) = true minus nominal rate-form matrices at this damage level."""
    A, B = blend(params, damage_on)
    A1, A2, Bw = rate_form(A, B)
    A1s, A2s, Bs = rate_form(params.A_nominal, params.B_nominal)
    return A1 - A1s, A2 - A2s, Bw - Bs


def synthetic_condition() -> ConditionNumbers:
    """NASA's quoted nominal model (75 kt, 300 ft) and the documented synthetic damage
    (``synthetic_damage``) as a condition's numbers: the same whatever the condition."""
    from ..aircraft import GTMState

    p = default_params()
    Ad, Bd = p.A_damaged, p.B_damaged
    z3 = jnp.zeros(3)
    pt = TrimPoint(
        state=GTMState(z3, z3, z3, z3), surfaces=p.surfaces_trim,
        throttle_pct=jnp.full(2, 100.0 * p.throttle), tas=p.speed_trim, alpha=p.alpha_trim,
        beta=p.beta_trim, theta=p.theta_trim, phi=p.phi_trim,
    )  # fmt: skip
    return ConditionNumbers(pt, pt, p.A_nominal, p.B_nominal, Ad, Bd, p.rho, jnp.asarray(True))


@dataclass(frozen=True)
class LinearPlant:
    """The linear rate plant (the paper's equation 1) as a Plant, static under jit, its numbers
    in LinearPlantParams. ``model``: whose
    matrices, "gtm" (the GTM linearised about its trims at the run's condition) or
    "nasa_synthetic" (``synthetic_condition``: no trim, NASA's condition whatever the run's)."""

    model: str = "gtm"
    n_state = 8  # not a field (no annotation)
    # what a config may ask of it (closed_loop/_config.py reads these, never the plant's name)
    exact_model: ClassVar[bool] = True  # its own matrices: inversion_model = 'true' allowed
    gusts: ClassVar[bool] = False  # no aerodynamics for Dryden turbulence to act on
    indirect_basis: ClassVar[str] = "reduced"  # what indirect_basis = 'auto' means for it

    def __post_init__(self):
        if self.model not in LINEAR_MODELS:
            raise ValueError(f"linear model {self.model!r}: expected one of {LINEAR_MODELS}")

    @classmethod
    def of(cls, structure) -> LinearPlant:
        """The plant a closed-loop structure names (its ``linear_model``)."""
        return cls(model=structure.linear_model)

    @property
    def condition_kind(self) -> str:
        """The key of its conditions' memo (closed_loop._numbers): the synthetic model has
        one set of numbers for every condition."""
        return "synthetic" if self.model == "nasa_synthetic" else "gtm"

    def solve_condition(self, eas_kt: float, altitude_ft: float, damage_case: int):
        """Its numbers at a condition, on the host (cached)."""
        if self.model == "nasa_synthetic":
            return synthetic_condition()
        return gtm_condition(eas_kt, altitude_ft, damage_case)

    def traced_condition(self, eas_kt: Array, altitude_ft: Array, damage_case: int):
        """Its numbers with the condition traced (scalars), inside the trace."""
        if self.model == "nasa_synthetic":
            return synthetic_condition()
        return gtm_condition_traced(eas_kt, altitude_ft, damage_case)

    def tables(self) -> None:
        """No tables: its numbers are matrices."""
        return None

    def params_and_model(
        self, cn: ConditionNumbers, damage_case: Array, onset_s: Array, tables: None
    ) -> tuple[LinearPlantParams, ControllerModel]:
        """Its pytree (the damaged aircraft about the damaged trim, blended from the nominal
        one by the damage level) and the controller's model for one run (traced); it knows its
        indirect truth from its own matrices (``indirect_truth``), so ``model.truth`` is nan."""
        d = cn.damaged
        pp = LinearPlantParams(
            A_nominal=cn.A_nominal, B_nominal=cn.B_nominal, A_damaged=cn.A_damaged,
            B_damaged=cn.B_damaged, surfaces_trim=d.surfaces, speed_trim=d.tas,
            alpha_trim=d.alpha, beta_trim=d.beta, theta_trim=d.theta, phi_trim=d.phi,
            rho=cn.rho, throttle=jnp.mean(d.throttle_pct) / 100.0,
        )  # fmt: skip
        return pp, controller_model(cn, d, jnp.full((3, 9), jnp.nan))

    def init(self, plant_params: LinearPlantParams) -> Array:
        return jnp.zeros(8)

    def damage_level(self, damage_case: Array, onset_reached: Array) -> Array:
        """The blend factor: 1 after the onset for a damaged case (case 0 is undamaged: the
        synthetic model's damaged matrices do not depend on the case number)."""
        return onset_reached * (damage_case != 0).astype(onset_reached.dtype)

    def derivative(self, plant_params, state, surfaces, damage_on):
        A, B = blend(plant_params, damage_on)
        return A @ state + B @ (surfaces - plant_params.surfaces_trim)

    def rates(self, d_state: Array) -> Array:
        """The angular-acceleration part of a derivative."""
        return d_state[RATES]

    def true_model(self, plant_params, damage_on) -> tuple[Array, Array, Array]:
        """(A1, A2, B) of Eq. (1) of the plant itself (the 'true' inversion model of tests)."""
        return rate_form(*blend(plant_params, damage_on))

    def indirect_truth(self, plant_params, model, damage_on) -> tuple[Array, Array]:
        """([dA1 dA2 dB] (3, 9) the reduced indirect weights should learn, valid)."""
        dA1, dA2, dB = true_increments(plant_params, damage_on)
        return jnp.concatenate([dA1, dA2, dB], axis=1), jnp.asarray(True)

    def sense(self, plant_params: LinearPlantParams, state: Array) -> Measurement:
        """The measurement without the true angular acceleration (``omega_dot`` is nan; no
        plant derivative evaluated). The closed loop uses this one."""
        p = plant_params
        V = p.speed_trim + state[IV]
        alpha = p.alpha_trim + state[IA]
        beta = p.beta_trim + state[IB]
        uvw = V * jnp.stack(
            [jnp.cos(alpha) * jnp.cos(beta), jnp.sin(beta), jnp.sin(alpha) * jnp.cos(beta)]
        )
        return Measurement(
            omega=state[RATES],
            x=state[XSTATES],
            V=V,
            alpha=alpha,
            beta=beta,
            rho=p.rho,
            theta=p.theta_trim + state[ITH],
            phi=p.phi_trim + state[IPHI],
            uvw=uvw,
            throttle=p.throttle,
            omega_dot=jnp.full(3, jnp.nan),
        )

    def measure(self, plant_params, state, surfaces, damage_on) -> Measurement:
        """``sense`` plus the true angular acceleration, the omega rows of the derivative."""
        sdot = self.derivative(plant_params, state, surfaces, damage_on)
        return self.sense(plant_params, state)._replace(omega_dot=sdot[RATES])
