"""Flow-angle excursions: ``alpha_excursion_peak`` and ``beta_excursion_peak``, the largest
|alpha - alpha_trim| and |beta - beta_trim| at the step times while the run is ok (rad): how far
the damaged aircraft is pushed from its trim towards the stall or the sideslip limits, which the
rate errors alone do not show."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import jnp
from ._base import Metric, Observer


@dataclass(frozen=True)
class Excursion(Observer):
    name = "excursion"
    metrics = (
        Metric("alpha_excursion_peak", "rad",
               "largest |alpha - alpha_trim| at the step times while ok"),
        Metric("beta_excursion_peak", "rad",
               "largest |beta - beta_trim| at the step times while ok"),
    )  # fmt: skip

    def init(self):
        return jnp.zeros(2)

    def observe(self, acc, step):
        return jnp.where(step.was_ok, jnp.maximum(acc, jnp.abs(step.sig.x[1:])), acc)

    def finalize(self, end):
        peak = end.acc[self.name]
        return peak[0], peak[1]


OBSERVER = Excursion()
