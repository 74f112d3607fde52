"""The run's ``status`` (0 ok, 1 diverged, 2 non-finite, 3 trim failed; -1 in a results file: not
run) and ``failure_time_s``, the time of the first failure (inf when ok)."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import jnp
from ._base import Metric, Observer


@dataclass(frozen=True)
class Status(Observer):
    name = "status"
    metrics = (
        Metric("status", "1",
               "run status: 0 ok, 1 diverged, 2 non-finite, 3 trim failed, -1 not run"),
        Metric("failure_time_s", "s", "time of the first failure (inf when ok)"),
    )  # fmt: skip

    def init(self):
        return jnp.asarray(jnp.inf)

    def observe(self, acc, step):
        return jnp.where(step.was_ok & ~step.now_ok, step.t_next, acc)

    def finalize(self, end):
        return end.status, end.acc[self.name]


OBSERVER = Status()
