"""``elevator_energy``: int (delta_e - delta_e,trim)^2 dt, a control effort (ODE quadrature)."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import jnp
from ._base import Metric, Observer


@dataclass(frozen=True)
class Effort(Observer):
    name = "effort"
    metrics = (
        Metric(
            "elevator_energy", "rad^2 s", "integral of the squared elevator deviation from trim"
        ),
    )

    def ode_init(self):
        return jnp.zeros(())

    def ode_derivative(self, state, stage):
        return stage.surf_dev[1] ** 2

    def finalize(self, end):
        return (end.ode[self.name],)


OBSERVER = Effort()
