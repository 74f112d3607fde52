"""Scalar objectives from a run's metrics, and the traced quantities a tuner constrains.

``objective_value`` is the one definition of the objective: ``simulate``'s metrics and the
gradient functions (``gradient.py``) both go through it, so a run has one value
(tests/test_tuning_objective.py).

Divergence a gradient can see (issue 9 item 2). A run that leaves its bounds freezes at the
failure time ``t_f``, so its ISE stops growing: without more, a descent prefers divergence (the
ISE falls from 2.34 at Gamma = 1e5 to 4.9e-3 at 1e9). The objective adds

- ``divergence_penalty * (T - t_f) / T`` for a failed run (status 1 or 2; 0 when ok): the earlier
  the failure, the larger; a run that never fails pays nothing;
- ``barrier_weight * bound_barrier``: ``sum dt max(0, u - 0.5)^2`` over the ok steps, with ``u``
  the largest fraction of any divergence bound in use (``Metrics.bound_usage_peak``); it grows
  smoothly as the run approaches its bounds, before any is crossed, and is what the gradient
  of a near-diverging (and of a diverged) run sees: ``t_f`` is piecewise constant in the
  parameters, its derivative 0.

So among runs that fail, the objective is larger the earlier they fail (and the harder they
pressed their bounds before), and a failing run is worse than the ok run just before the edge
as long as the penalty exceeds the tracking term (default 1.0 (rad/s)^2 s: 50x the ISE without
adaptation on the damaged GTM).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import parameters as names
from ..analysis.coupling import case_of, coupling_of
from ..analysis.excitation import array_module, learning_inputs, pe_levels
from ..analysis.loops import loop_plant_input
from ..analysis.margins import margins_traced
from ..closed_loop import STATUS_DIVERGED, STATUS_NONFINITE

AXIS_Q = 1
# every law's learning parameters (RunParams fields of the "learning" group)
LEARNING_FIELDS = tuple(f.name for f in names.RUN_FIELDS if f.group == "learning")


@dataclass(frozen=True)
class Objective:
    """J = sum_i w_i ISE_i + effort * int (delta_e - trim)^2 + hf * HF fraction
    + barrier_weight * bound_barrier + divergence_penalty * (T - t_f)/T [failed]."""

    ise_weights: tuple[float, float, float] = (0.0, 1.0, 0.0)
    effort_weight: float = 0.0
    hf_weight: float = 0.0
    barrier_weight: float = 1.0
    divergence_penalty: float = 1.0


def failed(metrics):
    """1.0 for a run that left its bounds or went non-finite (not for a trim failure)."""
    st = metrics.status
    return ((st == STATUS_DIVERGED) | (st == STATUS_NONFINITE)).astype(np.float64)


def remaining_fraction(metrics, horizon_s: float):
    """(T - t_f)/T of a failed run, 0 for an ok run."""
    xp = array_module(metrics.failure_time_s)
    tf = xp.where(xp.isfinite(metrics.failure_time_s), metrics.failure_time_s, horizon_s)
    return failed(metrics) * xp.clip((horizon_s - tf) / horizon_s, 0.0, 1.0)


def objective_value(objective: Objective, metrics, horizon_s: float):
    """The objective of one run (or a batch: leaves with a leading axis). JAX arrays (a traced
    run) give a JAX value; NumPy metrics (a host-side reduction, ``tuner.grid_values``) a NumPy
    one, with no small JAX programs compiled for it."""
    xp = array_module(metrics.ise)
    w = xp.asarray(objective.ise_weights, np.float64)
    j = xp.sum(w * metrics.ise, axis=-1)
    if objective.effort_weight:
        j = j + objective.effort_weight * metrics.elevator_energy
    if objective.hf_weight:
        j = j + objective.hf_weight * metrics.hf_fraction
    j = j + objective.barrier_weight * metrics.bound_barrier
    return j + objective.divergence_penalty * remaining_fraction(metrics, horizon_s)


def predicted_coupling(metrics, run, law: str):
    """``(g, c, kp, ki)`` ((1, 3) or (3,)): the bounded linear models' coupling of the run's laws
    (``analysis.coupling``) from the learning rates of ``run`` (RunParams) and the PE levels the
    run measured, and its PI gains; traceable (one run)."""
    pe = pe_levels(metrics.pe_alpha0, metrics.pe_alpha1, metrics.pe_gamma)
    li = learning_inputs({k: getattr(run, k) for k in LEARNING_FIELDS}, law)
    kp = jnp.stack([run.kp_p, run.kp_q, run.kp_r])
    ki = jnp.stack([run.ki_p, run.ki_q, run.ki_r])
    g, c = coupling_of(law, {**li, **pe, "kp": kp, "ki": ki})
    return g, c, kp, ki


def predicted_margins(metrics, run, law: str, axis: int = AXIS_Q):
    """The analysis' predicted delay margin (s) and phase margin (deg) of ``axis`` at the plant
    input (``analysis.loop_plant_input``, the ``plant_*`` margins of ``analyze_batch``) from the
    learning rates of ``run`` (RunParams) and the PE levels the run measured; traceable (one
    run: scalar leaves)."""
    g, c, kp, ki = predicted_coupling(metrics, run, law)
    m = margins_traced(*loop_plant_input(kp, ki, g, c))
    return m.delay_margin_s[0, axis], m.phase_margin_deg[0, axis]


def _margin(which: int, axis: int):
    """The quantity: predicted delay (``which`` 0) or phase (1) margin of ``axis``."""
    return lambda ctx: predicted_margins(ctx["metrics"], ctx["run"], ctx["law"], axis)[which]


def _coupling(which: int, axis: int):
    """The quantity: the coupling ``g`` (``which`` 0) or ``c`` (1) of ``axis``."""

    def value(ctx):
        v = predicted_coupling(ctx["metrics"], ctx["run"], ctx["law"])[which]
        return jnp.broadcast_to(v, (1, 3))[0, axis]

    return value


# the couplings per axis, traced: the aircraft loop's margin is found on the host from them
# (tuning/closed_loop.py) and its gradient chained through theirs
COUPLING_QUANTITIES = tuple(f"coupling_{k}_{a}" for k in "gc" for a in "pqr")

# the traced scalars a gradient function can return (ctx: metrics, run, objective, horizon, law)
QUANTITIES = {
    "objective": lambda ctx: objective_value(ctx["objective"], ctx["metrics"], ctx["horizon"]),
    "delay_margin_s": _margin(0, AXIS_Q),  # predicted, pitch axis, plant input
    "phase_margin_deg": _margin(1, AXIS_Q),
    "delay_margin_p_s": _margin(0, 0),  # roll
    "delay_margin_r_s": _margin(0, 2),  # yaw
    "phase_margin_p_deg": _margin(1, 0),
    "phase_margin_r_deg": _margin(1, 2),
    "hf_fraction": lambda ctx: ctx["metrics"].hf_fraction,
    "ise_p": lambda ctx: ctx["metrics"].ise[0],  # roll
    "ise_q": lambda ctx: ctx["metrics"].ise[AXIS_Q],
    "ise_r": lambda ctx: ctx["metrics"].ise[2],  # yaw
    **{q: _coupling(i // 3, i % 3) for i, q in enumerate(COUPLING_QUANTITIES)},
}
# each margin quantity's axis (the analysis' column)
MARGIN_AXES = {"delay_margin_s": AXIS_Q, "phase_margin_deg": AXIS_Q, "delay_margin_p_s": 0,
               "delay_margin_r_s": 2, "phase_margin_p_deg": 0, "phase_margin_r_deg": 2}  # fmt: skip
MARGIN_QUANTITIES = (*MARGIN_AXES, *COUPLING_QUANTITIES)  # need a law with an analysis


def law_of(structure) -> str | None:
    """The analysis law of a structure (``analysis.coupling.case_of``), or None where its laws
    have no bounded linear analysis."""
    try:
        return case_of(structure.law_names)
    except ValueError:
        return None
