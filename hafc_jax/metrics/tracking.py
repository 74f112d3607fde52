"""Rate tracking: ``ise`` (3,), int omega_e^2 dt (an ODE quadrature, 4th order), and
``max_abs_error`` (3,), max |omega_e| at the step times while the run is ok."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import jnp
from ._base import Metric, Observer


@dataclass(frozen=True)
class Tracking(Observer):
    name = "tracking"
    metrics = (
        Metric("ise", "(rad/s)^2 s", "integral of the squared rate tracking error, per axis", True),
        Metric("max_abs_error", "rad/s", "largest absolute rate tracking error at the step times",
               True),
    )  # fmt: skip

    def ode_init(self):
        return jnp.zeros(3)

    def ode_derivative(self, state, stage):
        return stage.omega_e**2

    def init(self):
        return jnp.zeros(3)

    def observe(self, acc, step):
        return jnp.where(step.was_ok, jnp.maximum(acc, jnp.abs(step.sig.omega_e)), acc)

    def finalize(self, end):
        return end.ode[self.name], end.acc[self.name]


OBSERVER = Tracking()
