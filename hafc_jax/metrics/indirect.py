"""``indirect_error``: ||Phi^T - [dA1 dA2 dB]||_F / ||[dA1 dA2 dB]||_F at the end, the truth from
the plant (``Plant.indirect_truth``; nan where it is unknown: docs/controller.md, "Metrics")."""

from __future__ import annotations

from dataclasses import dataclass

from ._base import Metric, Observer


@dataclass(frozen=True)
class IndirectError(Observer):
    name = "indirect"
    metrics = (
        Metric("indirect_error", "1",
               "relative error of the indirect weights against the true increments"),
    )  # fmt: skip

    def finalize(self, end):
        return (end.indirect_error,)


OBSERVER = IndirectError()
