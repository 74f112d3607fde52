"""Divergence seen by a gradient (issue 9, hafc_jax/tuning/objective.py): ``bound_usage_peak``,
the largest bound usage u = max(|omega|/bound_rate, |dalpha|, |dbeta|/bound_angle,
|dV|/(frac V0), ||W||, ||Phi||/bound_weight) at the step times while ok (u > 1 is a failure),
and ``bound_barrier``, its smooth barrier sum dt max(0, u - BARRIER_START)^2 over ok steps."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import jnp
from ._base import Metric, Observer

# the bound usage above which bound_barrier grows (a fraction of every divergence bound)
BARRIER_START = 0.5


@dataclass(frozen=True)
class Bounds(Observer):
    name = "bounds"
    metrics = (
        Metric("bound_usage_peak", "1",
               "largest use of the divergence bounds while ok (> 1 fails)"),
        Metric("bound_barrier", "s",
               "smooth barrier of the bound usage (the gradient's divergence term)"),
    )  # fmt: skip

    def init(self):
        z = jnp.zeros(())
        return z, z

    def observe(self, acc, step):
        peak, barrier = acc
        ok = step.was_ok
        excess = jnp.maximum(step.usage - BARRIER_START, 0.0)
        return (
            jnp.where(ok, jnp.maximum(peak, step.usage), peak),
            barrier + jnp.where(ok, step.dt * excess**2, 0.0),
        )

    def finalize(self, end):
        return end.acc[self.name]


OBSERVER = Bounds()
