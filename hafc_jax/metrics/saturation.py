"""``saturated_time_s``: time with any surface commanded beyond its position limit (counted at
the step times while the run is ok)."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import jnp
from ._base import Metric, Observer


@dataclass(frozen=True)
class Saturation(Observer):
    name = "saturation"
    metrics = (
        Metric("saturated_time_s", "s", "time with any surface command at its position limit"),
    )

    def init(self):
        return jnp.zeros(())

    def observe(self, acc, step):
        return acc + jnp.where(step.was_ok & jnp.any(step.sig.saturated), 1.0, 0.0)

    def finalize(self, end):
        return (end.acc[self.name] * end.dt,)


OBSERVER = Saturation()
