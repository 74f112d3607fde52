"""The plant interface shared by the nonlinear GTM and the linear rate plant.

A plant is a Python object that is static under ``jit``; its numbers travel as an explicit
pytree argument (``plant_params``) so that ``vmap`` can batch them.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

from jax import Array


class Measurement(NamedTuple):
    """What the controller sees of the plant (all angles in radians).

    omega: (3,) body rates [p, q, r], rad/s.
    x: (3,) inversion "trim state" deviations [V - V0 (ft/s), alpha - alpha0, beta - beta0].
    omega_dot: (3,) true angular acceleration, rad/s^2 (used only by the ideal estimate).
    """

    omega: Array
    x: Array
    V: Array
    alpha: Array
    beta: Array
    rho: Array
    theta: Array
    phi: Array
    uvw: Array
    throttle: Array  # throttle as a fraction (percent / 100), mean of the engines
    omega_dot: Array


class Plant(Protocol):
    """Pure-function plant. ``state`` is any pytree of arrays. Its class attributes say what a
    config may ask of it (the config's checks read these, never the plant's name)."""

    exact_model: bool  # has an exact (A1, A2, B) of its own: inversion_model = 'true' allowed
    gusts: bool  # Dryden turbulence (turbulence = 'dryden') acts on it
    indirect_basis: str  # the indirect basis indirect_basis = 'auto' means: 'reduced' or 'gtm'

    def init(self, plant_params: Any) -> Any: ...

    def damage_level(self, damage_case: Array, onset_reached: Array) -> Array:
        """The damage blend in [0, 1] once the onset time is reached (``onset_reached``)."""
        ...

    def rates(self, d_state: Any) -> Array:
        """The angular-acceleration part (3,) of a derivative of ``state``."""
        ...

    def true_model(self, plant_params: Any, damage_on: Array) -> tuple[Array, Array, Array]:
        """(A1, A2, B) of Eq. (1) of the plant itself, where it has one."""
        ...

    def indirect_truth(self, plant_params: Any, model: Any, damage_on: Array):
        """([dA1 dA2 dB] (3, 9), valid): what the reduced indirect weights should learn."""
        ...

    def derivative(self, plant_params: Any, state: Any, surfaces: Array, damage_on: Array) -> Any:
        """Time derivative of ``state`` for actual surface positions ``surfaces`` (3,) rad."""
        ...

    def sense(self, plant_params: Any, state: Any) -> Measurement:
        """What the sensors give, with ``omega_dot`` = nan and no derivative evaluated (the
        closed loop uses this in its hot path)."""
        ...

    def measure(
        self, plant_params: Any, state: Any, surfaces: Array, damage_on: Array
    ) -> Measurement:
        """``sense`` plus the true angular acceleration (for the ideal estimate and tests)."""
        ...
