"""The plant's numbers at a flight condition, batched and memoised; the plant computes them.

For each distinct condition (EAS, altitude, damage case) of a batch the plant solves its numbers
once (``Plant.solve_condition``: the GTM trimmed twice, nominal and with the run's damage, and
linearised about each trim, through the on-disk trim cache; the synthetic linear model has one
set for every condition). Conditions are memoised per process under the plant's
``condition_kind``. Always one condition at a time: a batched solve rounds differently from a
single one, and a condition's numbers (and so every run's) must not depend on which other
conditions a batch happened to hold (docs/hdf5.md, reproducibility). A trim that does not
converge is a per-run status (``converged`` False: the run gets ``STATUS_TRIM_FAILED``), never
an exception inside a batch. A traced condition is solved inside the trace
(``traced_condition_numbers``, the plant's ``traced_condition``).

``plant_and_model`` asks the plant for its pytree and the controller's model from a condition's
numbers and the run's damage settings (``Plant.params_and_model``, traced), so the numbers of a
run are leaves like any other. Nothing here branches on the plant: ``plant_of`` looks the
structure's plant up in ``hafc_jax.plant.PLANTS`` (a plant is one entry there, docs/design.md).
"""

from __future__ import annotations

import concurrent.futures
import functools
from collections import OrderedDict
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..plant import PLANTS
from ..plant.numbers import ConditionNumbers as ConditionNumbers
from ..plant.numbers import ControllerModel as ControllerModel
from ..plant.numbers import TrimPoint as TrimPoint
from ._structure import Structure


def plant_of(s: Structure):
    """The plant object of a structure (static under jit): ``PLANTS[s.plant].of(s)``."""
    return PLANTS[s.plant].of(s)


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
    plant = plant_of(structure)
    keys = [_key(plant.condition_kind, *row) for row in zip(e, a, k, strict=True)]
    unique = list(dict.fromkeys(keys))
    have = {}
    for key in unique:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            have[key] = _CACHE[key]
    missing = [key for key in unique if key not in have]
    if missing:  # host side, also when called inside a trace (a learning rate traced)
        have.update(_solve_top_level(missing, plant))
    rows = [have[key] for key in keys]
    return jax.tree_util.tree_map(lambda *xs: np.stack(xs), *rows)


def _solve_top_level(missing: list[tuple], plant) -> dict[tuple, ConditionNumbers]:
    """``_solve`` in a thread of its own. JAX's trace state and configuration contexts are per
    thread, so there the trims and linearisations run as top-level programs, traced and compiled
    as a direct ``trim`` call's, also when this is called inside a trace. (Under
    ``jax.ensure_compile_time_eval``, as before, every constant-only operation inside the trims'
    own traces was also folded eagerly, each a small XLA program compiled on its own: 174
    compilations for one condition where 4 are needed, tests/test_module_caches.py; a first
    ``hafc simulate`` 0.88x the time, benchmarks/start_time.py, docs/benchmarks.md "Start-up".
    Thread-local JAX contexts of the caller, e.g. ``jax.default_device``, do not reach the
    solve; the trims set their own precision.)"""
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        return pool.submit(_solve, missing, plant).result()


def _solve(missing: list[tuple], plant) -> dict[tuple, ConditionNumbers]:
    out = {}
    for key in missing:
        value = plant.solve_condition(*key[1:])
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
    return plant_of(structure).traced_condition(eas_kt, altitude_ft, damage_case)


def plant_and_model(
    structure: Structure, cn: ConditionNumbers, damage_case: Array, onset_s: Array, tables
) -> tuple[Any, ControllerModel]:
    """The plant's pytree and the controller's model of one run (traced): the plant's
    ``params_and_model``."""
    return plant_of(structure).params_and_model(cn, damage_case, onset_s, tables)


def aircraft_tables(structure: Structure):
    """The plant's tables (the GTM's, a shared, unbatched argument), else None."""
    return plant_of(structure).tables()
