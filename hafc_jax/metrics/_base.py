"""The metric-observer protocol: one object per family of metrics, in the manner of the laws.

An observer is a frozen, field-less dataclass (hashable, like a law) whose methods are pure
functions of explicit arguments; the loop (``closed_loop/_metrics.py``) holds the registry's
observers and asks nothing else of a metric:

- ``metrics``: the ``Metric`` s it reports (name, units, long name, per-axis or scalar), in
  the order of the results files and of ``closed_loop.Metrics``' fields;
- ``ode_init() -> state`` and ``ode_derivative(state, stage) -> d state / dt``: states that
  are integrated with the loop (RK4, 4th order: quadratures such as the ISE, filters such as
  the high-pass of the HF fraction), from the ``Stage`` signals at every RK4 stage;
- ``init() -> acc`` and ``observe(acc, step) -> acc``: running maxima and counters at the step
  times (``Step``: the first stage's signals and whether the run was and is ok);
- ``finalize(end) -> tuple``: the metrics' values from every observer's final states (``End``:
  ``end.ode[name]``, ``end.acc[name]`` by observer name) and the run's end.

Metric files import no JAX at module level (``hafc_jax.parameters`` reads their units and long
names, and ``hafc --help`` must not start JAX): they use ``hafc_jax._lazy``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple


class Metric(NamedTuple):
    """A reported number: its name (a results dataset, a ``Metrics`` field), its CF ``units``
    ("1": dimensionless), its ``long_name`` and whether it has one value per axis (3,)."""

    name: str
    units: str
    long_name: str
    per_axis: bool = False


class Stage(NamedTuple):
    """What an observer's ODE part may read at one evaluation of the loop (each RK4 stage)."""

    omega_e: Any  # (3,) rate tracking error omega_m - omega (rad/s)
    surf_dev: Any  # (3,) applied surfaces minus trim (rad)
    in_window: Any  # 1 inside the persistent-excitation window, 0 outside
    hf_cutoff: Any  # rad/s, the high-pass corner (hf_cutoff_factor * ref_a[q])
    beta_d: Any  # (46,) the sigma-pi basis
    Theta: Any  # (n_theta,) the indirect regressor


class Step(NamedTuple):
    """What an observer may read at a step time t_k (the state before the step)."""

    sig: Any  # closed_loop's Signals at t_k: omega, omega_m, x, omega_e, command, u_cmd,
    #           applied, saturated, ePb, u_d (each (3,))
    W: Any  # the direct slot's weights (zeros without a direct law)
    Phi: Any  # the model slot's weights (zeros without an indirect law)
    was_ok: Any  # the run was ok before this step (observers count only then)
    now_ok: Any  # and is ok after it
    in_window: Any  # 1 when t_k lies in the PE window
    t_next: Any  # t_k + dt (a failure in this step is stamped at it)
    usage: Any  # the largest fraction of a divergence bound in use at t_k
    dt: float


class End(NamedTuple):
    """The run's end: every observer's ODE state and accumulator by observer name, the final
    weights, the status and the plant's indirect error (nan where its truth is unknown)."""

    ode: dict
    acc: dict
    W: Any
    Phi: Any
    status: Any
    dt: float
    indirect_error: Any


@dataclass(frozen=True)
class Observer:
    """Base of every observer: no state (override what the observer has)."""

    name: ClassVar[str] = ""
    metrics: ClassVar[tuple[Metric, ...]] = ()

    def ode_init(self):
        return ()

    def ode_derivative(self, state, stage: Stage):
        return ()

    def init(self):
        return ()

    def observe(self, acc, step: Step):
        return acc

    def finalize(self, end: End) -> tuple:
        raise NotImplementedError
