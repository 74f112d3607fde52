"""First-order surface actuators with position and rate limits (pure functions).

    delta_dot = clip((clip(command, lower, upper) - delta) / tau, -rate_limit, rate_limit)

Defaults (order [aileron, elevator, rudder]) and why:
- position limits: aileron +-20 deg, elevator +-30 deg, rudder +-30 deg, NASA's trim bounds in
  GTM_DesignSim ``trimgtm.m`` (AilLim, EleLim, RudLim). They are the authority the study's
  flight condition is chosen against (docs/aircraft.md).
- time constant tau = 0.025 s (corner 40 rad/s, 6.4 Hz): a fast servo of a 5.5%-scale model,
  well above the short-period (6.7 rad/s) and the rate loop's bandwidth, so the actuator is a small
  phase lag as in the paper, not a dominant mode; it is also resolved by the closed loop's RK4 step
  (dt/tau = 0.4 at dt = 0.01 s: monotone, no overshoot of the limits).
- rate limit 150 deg/s: typical of loaded hobby-class servos that fly the T2; inactive for small
  doublets, active for saturating commands.
GTM_DesignSim's own actuator blocks live in its Simulink model, which is not part of the vendored
data; these defaults are ours and documented as such.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from .. import parameters as names


class ActuatorParams(NamedTuple):
    time_constant: Array  # (3,) s
    rate_limit: Array  # (3,) rad/s
    lower: Array  # (3,) rad
    upper: Array  # (3,) rad


# the defaults, declared once with the config's numbers (hafc_jax/parameters.py; why these
# values: this module's docstring)
TIME_CONSTANT_S = names.ACTUATOR_TAU_S
RATE_LIMIT_RAD_S = names.RATE_LIMIT_RAD_S
POSITION_LIMIT_RAD = names.POSITION_LIMIT_RAD  # symmetric: lower = -upper


def default_actuator_params() -> ActuatorParams:
    """NASA's GTM T2 actuators: first-order lag ``TIME_CONSTANT_S``, rate and position limits."""
    return ActuatorParams(
        time_constant=jnp.full(3, TIME_CONSTANT_S),
        rate_limit=jnp.asarray(RATE_LIMIT_RAD_S),
        lower=-jnp.asarray(POSITION_LIMIT_RAD),
        upper=jnp.asarray(POSITION_LIMIT_RAD),
    )


def actuator_rate(params: ActuatorParams, command: Array, position: Array) -> Array:
    """(3,) surface rate, rad/s, for the commanded and current positions (rad)."""
    target = jnp.clip(command, params.lower, params.upper)
    rate = (target - position) / params.time_constant
    return jnp.clip(rate, -params.rate_limit, params.rate_limit)


def saturated(params: ActuatorParams, command: Array) -> Array:
    """(3,) bool: the command lies outside the position limits (for integrator hold)."""
    return (command < params.lower) | (command > params.upper)
