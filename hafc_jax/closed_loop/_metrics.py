"""The loop's side of the metric observers (hafc_jax/metrics/): their states held in the loop
and the scan carry (memory flat in the horizon), the ``Metrics`` they fill, and the saved
history."""

from __future__ import annotations

from typing import NamedTuple

from jax import Array

from .. import parameters as _names
from ..metrics import HISTORY, METRICS, OBSERVERS, End, Sample, Stage, Step

STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_NONFINITE = 2
STATUS_TRIM_FAILED = 3  # the run's flight condition does not trim: nothing was simulated
STATUS_NAMES = _names.STATUS_NAMES  # the one table (hafc_jax/parameters.py)


# Per-run metrics, one field per metric of the observers (hafc_jax/metrics/registry.py, in
# order; docs/controller.md defines each): generated, so a new observer adds its fields here
Metrics = NamedTuple("Metrics", [(m.name, Array) for m in METRICS.values()])
Metrics.__doc__ = "Per-run metrics: " + ", ".join(
    f"{m.name}{' (3,)' if m.per_axis else ''} [{m.units}]" for m in METRICS.values()
)


# Decimated time series (every ``save_every`` steps), one field per declared output
# (hafc_jax/metrics/history.py, in order): generated, as Metrics
History = NamedTuple("History", [(o.name, Array) for o in HISTORY])
History.__doc__ = "Decimated time series (every save_every steps): " + ", ".join(
    f"{o.name} [{o.units}]" for o in HISTORY
)


def history_sample(sample: Sample) -> History:
    """One sample of every history output at a step time."""
    return History(*(o.sample(sample) for o in HISTORY))


class FinalWeights(NamedTuple):
    """The adaptive weights at the end of the run (or at the freeze of a failed run)."""

    W: Array  # (46, 3) direct weights
    Phi: Array  # (n_theta, 3) indirect weights (Phi^T = [dA1_hat dA2_hat dB_hat], reduced basis)


class Trajectory(NamedTuple):
    metrics: Metrics
    history: History
    final: FinalWeights


def ode_init() -> tuple:
    """Every observer's ODE states at t = 0 (``LoopState.metrics``), in registry order."""
    return tuple(o.ode_init() for o in OBSERVERS)


def ode_derivative(states: tuple, stage: Stage) -> tuple:
    """d/dt of every observer's ODE states at one evaluation of the loop."""
    return tuple(o.ode_derivative(x, stage) for o, x in zip(OBSERVERS, states, strict=True))


def init_accumulators() -> tuple:
    """Every observer's running accumulators at t = 0 (the scan carry), in registry order."""
    return tuple(o.init() for o in OBSERVERS)


def observe(accs: tuple, step: Step) -> tuple:
    """Every observer's accumulators after step t_k (``step``: its signals and whether the run
    was and is ok)."""
    return tuple(o.observe(a, step) for o, a in zip(OBSERVERS, accs, strict=True))


def finalize(states: tuple, accs: tuple, W, Phi, status, dt: float, indirect_error) -> Metrics:
    """The metrics from every observer's final states and the run's end."""
    end = End(
        ode={o.name: x for o, x in zip(OBSERVERS, states, strict=True)},
        acc={o.name: a for o, a in zip(OBSERVERS, accs, strict=True)},
        W=W, Phi=Phi, status=status, dt=dt, indirect_error=indirect_error,
    )  # fmt: skip
    values = []
    for o in OBSERVERS:
        out = tuple(o.finalize(end))
        if len(out) != len(o.metrics):
            raise ValueError(f"observer {o.name!r} finalized {len(out)} values for "
                             f"{len(o.metrics)} metrics")  # fmt: skip
        values += out
    return Metrics(*values)
