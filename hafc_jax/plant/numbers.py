"""What a plant computes at a flight condition, and what it gives the controller.

A plant (``base.Plant``) owns its numbers: at a condition (EAS, altitude, damage case) it solves
its ``ConditionNumbers`` (``solve_condition`` on the host, through the caches;
``traced_condition`` inside a trace, the condition differentiable), and from them and a run's
damage settings it builds its own parameter pytree and the controller's ``ControllerModel``
(``params_and_model``). The GTM's trims and linearisations serve both the nonlinear GTM and the
linear plant linearised from it; this module holds them (``gtm_condition``,
``gtm_condition_traced``) and the model both plants give the controller (``controller_model``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..control import BasisScales

# in the 8-state [V alpha beta p q r phi theta]: the rates and the inversion's trim states
RATES = slice(3, 6)
XSTATES = slice(0, 3)


def rate_form(A: Array, B: Array) -> tuple[Array, Array, Array]:
    """(A1, A2, B_omega) of Eq. (1) from the 8-state model (omega rows)."""
    return A[RATES, RATES], A[RATES, XSTATES], B[RATES]


class TrimPoint(NamedTuple):
    """What the loop needs of one trim (GTM state, surfaces rad, throttle percent)."""

    state: Any  # GTMState (zeros for the synthetic linear model)
    surfaces: Array  # (3,)
    throttle_pct: Array  # (2,)
    tas: Array  # ft/s
    alpha: Array
    beta: Array
    theta: Array
    phi: Array


class ConditionNumbers(NamedTuple):
    """Trims and 8-state linearisations at one condition (a pytree: batchable)."""

    nominal: TrimPoint  # the undamaged aircraft's trim
    damaged: TrimPoint  # the trim with the run's damage (= nominal for case 0)
    A_nominal: Array  # (8, 8) nominal aircraft about the nominal trim
    B_nominal: Array  # (8, 3) per rad
    A_damaged: Array  # (8, 8) damaged aircraft about the damaged trim
    B_damaged: Array
    rho: Array  # slug/ft^3 at the altitude
    converged: Array  # bool: both trims converged


class ControllerModel(NamedTuple):
    """The inversion's nominal model (A1*, A2*, B*), trim surfaces and basis scales (pytree)."""

    A1s: Array
    A2s: Array
    Bs: Array
    surfaces_trim: Array
    scales: BasisScales
    # (3, 9) [dA1 dA2 dB] the reduced indirect basis should learn, where the plant knows it
    # from its numbers (the GTM: damaged minus nominal linearisation, rate form); nan where not
    # meaningful (``Plant.indirect_truth`` reads it or its own matrices)
    truth: Array


def controller_model(cn: ConditionNumbers, start: TrimPoint, truth: Array) -> ControllerModel:
    """The inversion's model: the nominal aircraft linearised about its trim (rate form of
    A_nominal, B_nominal), at the trim ``start`` the run begins in."""
    A1s, A2s, Bs = rate_form(cn.A_nominal, cn.B_nominal)
    return ControllerModel(
        A1s=A1s, A2s=A2s, Bs=Bs, surfaces_trim=start.surfaces,
        scales=BasisScales(rho_v2_trim=cn.rho * start.tas**2, speed_trim=start.tas),
        truth=truth,
    )  # fmt: skip


def where(c, a, b):
    """``jnp.where`` leaf by leaf of two pytrees of the same structure."""
    return jax.tree_util.tree_map(lambda u, v: jnp.where(c, u, v), a, b)


def _point(tr) -> TrimPoint:
    return TrimPoint(
        state=tr.state, surfaces=tr.controls.surfaces, throttle_pct=tr.controls.throttle_pct,
        tas=tr.tas, alpha=tr.alpha, beta=tr.beta, theta=tr.theta, phi=tr.phi,
    )  # fmt: skip


def _density(altitude_ft) -> np.ndarray:
    from ..aircraft.atmosphere import atmosphere

    # in NumPy (the same arithmetic on float64 scalars: equal bit for bit to JAX's eager
    # operations, tests/test_host_arrays.py), not five small XLA programs per process
    return np.asarray(atmosphere(np.float64(altitude_ft)).density)


def _numbers(tr0, trd, lin0, lind, rho, converged) -> ConditionNumbers:
    """The numbers of a condition from its two trims and their linearisations."""
    return ConditionNumbers(
        nominal=_point(tr0), damaged=_point(trd),
        A_nominal=lin0.A, B_nominal=lin0.B, A_damaged=lind.A, B_damaged=lind.B,
        rho=rho, converged=converged,
    )  # fmt: skip


def gtm_condition(e: float, a: float, k: int) -> ConditionNumbers:
    """The GTM's trims (nominal and case ``k``) and linearisations at one condition, through the
    on-disk trim cache (hafc_jax.cache: no cold start); NumPy leaves."""
    from ..cache import cached_trim_and_linearize

    tr0, lin0 = cached_trim_and_linearize(e, a, 0)
    trd, lind = cached_trim_and_linearize(e, a, k) if k else (tr0, lin0)
    converged = np.asarray(tr0.converged) & np.asarray(trd.converged)
    return _numbers(tr0, trd, lin0, lind, _density(a), converged)


def gtm_condition_traced(eas_kt: Array, altitude_ft: Array, damage_case: int) -> ConditionNumbers:
    """``gtm_condition`` inside a trace (scalar ``eas_kt`` and ``altitude_ft`` traced): the
    trims differentiable by the implicit function theorem (``aircraft.trim``), not cached; the
    same arithmetic, so a run gives the cached path's values to rounding."""
    from ..aircraft import load_gtm
    from ..aircraft.atmosphere import atmosphere
    from ..aircraft.linearize import linearize_traced
    from ..aircraft.trim import trim_traced

    gtm = load_gtm()

    def trimmed(k: int):
        tr = trim_traced(gtm, eas_kt, altitude_ft, k)
        on = jnp.asarray(float(k > 0))
        return tr, linearize_traced(gtm, tr, jnp.asarray(k, jnp.int32), on)

    tr0, lin0 = trimmed(0)
    trd, lind = trimmed(damage_case) if damage_case else (tr0, lin0)
    converged = tr0.converged & trd.converged
    return _numbers(tr0, trd, lin0, lind, atmosphere(altitude_ft).density, converged)
