"""The plant's numbers at a flight condition: trims and linearisations, batched and cached.

For each distinct condition (EAS, altitude, damage case) of a batch the GTM is trimmed twice
(nominal, and with the run's damage) and linearised about each trim. Conditions are memoised per
process; each new condition comes from the on-disk trim cache (``hafc_jax.cache``, keyed by
the model data, the condition and the code version) or is solved by the one-condition ``trim``
and ``linearize`` (~10 ms each once compiled). Always one condition at a time: a batched solve
rounds differently from a single one, and a condition's numbers (and so every run's) must not
depend on which other conditions a batch happened to hold (docs/hdf5.md, reproducibility). A
trim that does not converge is a per-run status
(``converged`` False: the run gets ``STATUS_TRIM_FAILED``), never an exception inside a batch.

``plant_and_model`` turns a condition's numbers and the run's parameters into the plant's
pytree and the controller's model, traced (the damage onset picks the starting trim), so the
numbers of a run are leaves like any other:

- plant = 'linear', linear_model = 'gtm': the damaged GTM linearised about its own trim is the
  truth (A, B of Eq. (1)); the inversion uses the nominal GTM linearised about the nominal trim
  at the same condition (A1*, A2*, B*).
- plant = 'linear', linear_model = 'nasa_synthetic': NASA's quoted nominal model and the
  documented synthetic damage of ``plant.linear.synthetic_damage`` (no trim: the condition is
  NASA's 75 kt / 300 ft whatever eas_kt and altitude_ft say).
- plant = 'gtm': the nonlinear GTM, started in the damaged trim (or in the nominal trim when the
  damage comes on later, damage_onset_s > 0); inversion model as for the linear GTM plant.
"""

from __future__ import annotations

import functools
from collections import OrderedDict
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..control import BasisScales
from ..plant import linear
from ..plant.gtm import GTMPlantParams
from ._structure import Structure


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
    # (3, 9) [dA1 dA2 dB] of the GTM's linearisation (damaged minus nominal, rate form), the
    # truth of the reduced indirect basis on the GTM plant; nan where not meaningful
    truth_gtm: Array


def _point(tr) -> TrimPoint:
    return TrimPoint(
        state=tr.state, surfaces=tr.controls.surfaces, throttle_pct=tr.controls.throttle_pct,
        tas=tr.tas, alpha=tr.alpha, beta=tr.beta, theta=tr.theta, phi=tr.phi,
    )  # fmt: skip


def _condition(tr0, trd, lin0, lind, rho) -> ConditionNumbers:
    return ConditionNumbers(
        nominal=_point(tr0), damaged=_point(trd),
        A_nominal=lin0.A, B_nominal=lin0.B, A_damaged=lind.A, B_damaged=lind.B,
        rho=rho, converged=np.asarray(tr0.converged) & np.asarray(trd.converged),
    )  # fmt: skip


def _density(altitude_ft) -> np.ndarray:
    from ..aircraft.atmosphere import atmosphere

    # in NumPy (the same arithmetic on float64 scalars: equal bit for bit to JAX's eager
    # operations, tests/test_host_arrays.py), not five small XLA programs per process
    return np.asarray(atmosphere(np.float64(altitude_ft)).density)


def _one_condition(e: float, a: float, k: int) -> ConditionNumbers:
    """One condition through the on-disk trim cache (hafc_jax.cache: no cold start)."""
    from ..cache import cached_trim_and_linearize

    tr0, lin0 = cached_trim_and_linearize(e, a, 0)
    trd, lind = cached_trim_and_linearize(e, a, k) if k else (tr0, lin0)
    return _condition(tr0, trd, lin0, lind, _density(a))


def _synthetic() -> ConditionNumbers:
    from ..aircraft import GTMState

    p = linear.default_params()
    Ad, Bd = p.A_damaged, p.B_damaged
    z3 = jnp.zeros(3)
    pt = TrimPoint(
        state=GTMState(z3, z3, z3, z3), surfaces=p.surfaces_trim,
        throttle_pct=jnp.full(2, 100.0 * p.throttle), tas=p.speed_trim, alpha=p.alpha_trim,
        beta=p.beta_trim, theta=p.theta_trim, phi=p.phi_trim,
    )  # fmt: skip
    return ConditionNumbers(pt, pt, p.A_nominal, p.B_nominal, Ad, Bd, p.rho, jnp.asarray(True))


# host-side memo: condition -> NumPy numbers, least recently used first; at most CACHE_SIZE
# conditions (a long-lived process sweeping many conditions keeps a bounded memory)
CACHE_SIZE = 4096
_CACHE: OrderedDict[tuple, ConditionNumbers] = OrderedDict()


def clear_condition_cache() -> None:
    """Forget every memoised condition (the disk cache of trims stays)."""
    _CACHE.clear()


def _remember(key: tuple, value: ConditionNumbers) -> ConditionNumbers:
    _CACHE[key] = value
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


def _key(kind: str, e: float, a: float, k: int) -> tuple:
    return (kind, float(e), float(a), int(k))


def condition_numbers(structure: Structure, eas_kt, altitude_ft, damage_case) -> ConditionNumbers:
    """Numbers for each row of ``eas_kt, altitude_ft, damage_case`` (arrays (N,), concrete);
    every leaf with a leading axis N. New conditions are solved one at a time (see above)."""
    e = np.atleast_1d(np.asarray(eas_kt, np.float64))
    a = np.atleast_1d(np.asarray(altitude_ft, np.float64))
    k = np.atleast_1d(np.asarray(damage_case, np.int64))
    e, a, k = np.broadcast_arrays(e, a, k)
    synthetic = structure.plant == "linear" and structure.linear_model == "nasa_synthetic"
    kind = "synthetic" if synthetic else "gtm"
    keys = [_key(kind, *row) for row in zip(e, a, k, strict=True)]
    unique = list(dict.fromkeys(keys))
    have = {}
    for key in unique:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            have[key] = _CACHE[key]
    missing = [key for key in unique if key not in have]
    if missing:  # host side, also when called inside a trace (a learning rate traced):
        with jax.ensure_compile_time_eval():  # the trims run as top-level programs, not traced
            have.update(_solve(missing, synthetic))
    rows = [have[key] for key in keys]
    return jax.tree_util.tree_map(lambda *xs: np.stack(xs), *rows)


def _solve(missing: list[tuple], synthetic: bool) -> dict[tuple, ConditionNumbers]:
    out = {}
    for key in missing:
        value = _synthetic() if synthetic else _one_condition(*key[1:])
        out[key] = _remember(key, jax.tree_util.tree_map(np.asarray, value))
    return out


def traced_condition_numbers(
    structure: Structure, eas_kt: Array, altitude_ft: Array, damage_case: int
) -> ConditionNumbers:
    """The numbers of a condition whose ``eas_kt`` and ``altitude_ft`` are traced (jit, vmap,
    grad, jacfwd over them; scalars, or arrays (N,) solved row by row under ``vmap``), inside
    the trace: the trims (``aircraft.trim``, differentiable by the implicit function theorem)
    and their linearisations, not cached. ``damage_case`` is one concrete case (it picks the
    damaged aircraft's tables and the trim's unknowns). The same arithmetic as the cached path,
    so a run gives the cached path's values to rounding (tests/test_condition_traced.py)."""
    eas_kt, altitude_ft = jnp.broadcast_arrays(
        jnp.asarray(eas_kt, jnp.float64), jnp.asarray(altitude_ft, jnp.float64)
    )
    if eas_kt.ndim:
        one = functools.partial(traced_condition_numbers, structure, damage_case=damage_case)
        return jax.vmap(one)(eas_kt, altitude_ft)
    if structure.plant == "linear" and structure.linear_model == "nasa_synthetic":
        return _synthetic()  # NASA's condition whatever eas_kt and altitude_ft say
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
    return ConditionNumbers(
        nominal=_point(tr0), damaged=_point(trd),
        A_nominal=lin0.A, B_nominal=lin0.B, A_damaged=lind.A, B_damaged=lind.B,
        rho=atmosphere(altitude_ft).density, converged=tr0.converged & trd.converged,
    )  # fmt: skip


def _where(c, a, b):
    return jax.tree_util.tree_map(lambda u, v: jnp.where(c, u, v), a, b)


def plant_and_model(
    structure: Structure, cn: ConditionNumbers, damage_case: Array, onset_s: Array, tables
) -> tuple[Any, ControllerModel]:
    """The plant's pytree and the controller's model of one run (traced)."""
    if structure.plant == "linear":
        d = cn.damaged
        pp = linear.LinearPlantParams(
            A_nominal=cn.A_nominal, B_nominal=cn.B_nominal, A_damaged=cn.A_damaged,
            B_damaged=cn.B_damaged, surfaces_trim=d.surfaces, speed_trim=d.tas,
            alpha_trim=d.alpha, beta_trim=d.beta, theta_trim=d.theta, phi_trim=d.phi,
            rho=cn.rho, throttle=jnp.mean(d.throttle_pct) / 100.0,
        )  # fmt: skip
        A1s, A2s, Bs = linear.rate_form(cn.A_nominal, cn.B_nominal)
        truth = jnp.full((3, 9), jnp.nan)
        start = d
    else:
        later = onset_s > 0  # damage comes on later: start in the nominal trim
        start = _where(later, cn.nominal, cn.damaged)
        pp = GTMPlantParams(
            gtm=tables, damage_case=jnp.asarray(damage_case, jnp.int32),
            initial_state=start.state, speed_trim=start.tas, alpha_trim=start.alpha,
            beta_trim=start.beta, throttle_pct=start.throttle_pct,
        )  # fmt: skip
        A1s, A2s, Bs = linear.rate_form(cn.A_nominal, cn.B_nominal)
        A1d, A2d, Bd = linear.rate_form(cn.A_damaged, cn.B_damaged)
        inc = jnp.concatenate([A1d - A1s, A2d - A2s, Bd - Bs], axis=1)
        truth = jnp.where(later, jnp.nan, inc)
    model = ControllerModel(
        A1s=A1s, A2s=A2s, Bs=Bs, surfaces_trim=start.surfaces,
        scales=BasisScales(rho_v2_trim=cn.rho * start.tas**2, speed_trim=start.tas),
        truth_gtm=truth,
    )  # fmt: skip
    return pp, model


def aircraft_tables(structure: Structure):
    """The GTM's tables for the nonlinear plant (a shared, unbatched argument), else None."""
    if structure.plant != "gtm":
        return None
    from ..aircraft import load_gtm

    return load_gtm()
