"""Values and Jacobians of run quantities with respect to chosen run parameters.

``gradient_function(structure, names, coords, quantities, objective, mode, batched)`` is one
jitted function per combination of those (an ``lru_cache`` keyed by hashable things only:
the frozen ``Structure``, tuples of names, the frozen ``Objective``), taking
``(x, run_params, tables, vectors, condition_numbers)`` and returning ``(values (k,),
jacobian (k, n), metrics)``; ``x`` are the chosen parameters in their coordinates
(``"log"``: ``x = ln p``, the Jacobian is then ``dQ/d ln p``; ``"linear"``: ``x = p``).
A name may be an axis group (``kp``, ``ki``, ``ref_a``): one number sets the three axes.
Every number, including those not chosen, is a traced argument: a new value never recompiles.

Mode (``choose_mode``): ``"forward"`` (``jax.jacfwd``: n tangents pushed with the run, no tape,
memory flat in the horizon, cost growing with n) when ``n <= max(FORWARD_MAX, k)``, else
``"reverse"`` (``jax.jacrev`` through the scan with ``jax.checkpoint`` on every step: memory the
carry per step, cost growing with the k outputs). ``benchmarks/gradient_cost.py`` measures both.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import parameters as pnames
from ..cache.programs import DiskProgram
from ..closed_loop import (
    ConfigError,
    SimConfig,
    Structure,
    batch_devices,
    check_precision,
    default_params,
    inputs,
    plant_of,
    run_chunked,
    run_condition,
    structure,
)
from ..host_arrays import device_array
from .objective import MARGIN_QUANTITIES, QUANTITIES, Objective, law_of

MODES = ("auto", "forward", "reverse")
FORWARD_MAX = 4  # forward mode up to this many parameters (or as many as outputs)
COORDS = ("log", "linear")
DEFAULT_OBJECTIVE = Objective()


class GradResult(NamedTuple):
    values: Any  # (k,) or (N, k): the quantities, in order
    jacobian: Any  # (k, n) or (N, k, n): d quantity / d coordinate
    metrics: Any  # the runs' Metrics
    quantities: tuple[str, ...]
    names: tuple[str, ...]
    coords: tuple[str, ...]
    mode: str


def choose_mode(n_params: int, n_outputs: int = 1, mode: str = "auto") -> str:
    """The differentiation mode: ``mode`` itself unless "auto", which picks forward mode for
    few parameters (at most ``FORWARD_MAX`` or the number of outputs) and reverse otherwise."""
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {MODES}, got {mode!r}")
    if mode != "auto":
        return mode
    return "forward" if n_params <= max(FORWARD_MAX, n_outputs) else "reverse"


def _fields(name: str) -> tuple[str, ...]:
    if name in pnames.AXIS_GROUPS:
        return pnames.AXIS_GROUPS[name]
    if name not in pnames.FIELDS:
        raise ConfigError(f"unknown run parameter {name!r}")
    if pnames.FIELDS[name].integer:
        raise ConfigError(f"{name} cannot be differentiated (an integer)")
    if name in pnames.CONDITION_FIELDS[:3]:
        raise ConfigError(
            f"{name} cannot be differentiated here: it sets the trim, which batched runs solve"
            " on the host (jax.grad of closed_loop.simulate differentiates it: docs/design.md)"
        )
    return (name,)


def to_params(x, coords: tuple[str, ...]):
    """Run-parameter values from coordinates ``x (..., n)``."""
    cols = [jnp.exp(x[..., i]) if c == "log" else x[..., i] for i, c in enumerate(coords)]
    return jnp.stack(cols, -1)


def params_of(x, coords: tuple[str, ...]) -> np.ndarray:
    """``to_params`` of host coordinates, as NumPy, through one jitted program (its eager
    operations compile one small program each, in every process); the eager operations' bytes
    (tests/test_host_arrays.py)."""
    return np.asarray(_to_params_jit(device_array(x, np.float64), tuple(coords)))


_to_params_jit = jax.jit(to_params, static_argnums=1)


def to_coords(p, coords: tuple[str, ...]):
    p = np.asarray(p, np.float64)
    for i, c in enumerate(coords):
        if c == "log" and np.any(p[..., i] <= 0):
            raise ConfigError("a parameter in log coordinates must be > 0")
    cols = [np.log(p[..., i]) if c == "log" else p[..., i] for i, c in enumerate(coords)]
    return np.stack(cols, -1)


@dataclasses.dataclass(frozen=True)
class _Quantities:
    """The differentiated function: the quantities ``(Q,)`` (and, as auxiliary output, their
    values and the run's metrics) at the point ``x`` in the tuner's coordinates."""

    s: Structure
    plant: Any
    names: tuple[str, ...]
    coords: tuple[str, ...]
    quantities: tuple[str, ...]
    objective: Objective
    law: Any

    def __call__(self, x, run, tables, vectors, cn):
        p = to_params(x, self.coords)
        repl = {f: p[i] for i, name in enumerate(self.names) for f in _fields(name)}
        run = run._replace(**repl)
        traj = run_condition(self.s, self.plant, tables, vectors, run, cn)
        ctx = dict(metrics=traj.metrics, run=run, objective=self.objective,
                   horizon=self.s.n_steps * self.s.dt, law=self.law)  # fmt: skip
        vals = jnp.stack([jnp.asarray(QUANTITIES[q](ctx), jnp.float64) for q in self.quantities])
        return vals, (vals, traj.metrics)


@functools.lru_cache(maxsize=64)
def gradient_function(
    s: Structure,
    names: tuple[str, ...],
    coords: tuple[str, ...],
    quantities: tuple[str, ...] = ("objective",),
    objective: Objective = DEFAULT_OBJECTIVE,
    mode: str = "auto",
    batched: bool = False,
):
    """The jitted ``(x, run, tables, vectors, cn) -> (values, jacobian, metrics)`` (see module
    docstring); ``batched``: ``x``, ``run`` and ``cn`` carry a leading batch axis, computed in
    fixed-size chunks (``ChunkedGradient``)."""
    for q in quantities:
        if q not in QUANTITIES:
            raise ConfigError(f"unknown quantity {q!r}; expected one of {tuple(QUANTITIES)}")
    law = law_of(s)
    if law is None and any(q in MARGIN_QUANTITIES for q in quantities):
        raise ConfigError(f"no predicted margin for the laws {list(s.law_names)}")
    for n in names:
        _fields(n)
    mode = choose_mode(len(names), len(quantities), mode)
    if mode == "reverse":
        s = dataclasses.replace(s, checkpoint=True)
    f = _Quantities(s, plant_of(s), names, coords, quantities, objective, law)
    jac = jax.jacfwd if mode == "forward" else jax.jacrev

    def one(x, run, tables, vectors, cn):
        j, (vals, metrics) = jac(f, has_aux=True)(x, run, tables, vectors, cn)
        return vals, j, metrics

    key = (s, names, coords, quantities, objective, mode)
    if not batched:
        return DiskProgram(one, "tuning.gradient", key)

    def rows(tables, vectors, x, run, cn):  # run_chunked's order: shared, then batched
        return one(x, run, tables, vectors, cn)

    batch = jax.vmap(rows, in_axes=(None, None, 0, 0, 0))
    return ChunkedGradient(DiskProgram(batch, "tuning.gradient_batch", key))


# The batched gradient's one chunk size. Unlike the forward run's chunks (closed_loop._devices:
# 8 and 64 rows give the same numbers), the tangent program rounds differently for different
# row counts (measured: GTM direct law, forward mode, 8 vs 16 rows differ in J, dJ and the
# metrics of 6 of 64 rows), so it has a single size; within a chunk a row's position does not
# matter. On an accelerator wider (not measured here: no GPU has been lent).
GRADIENT_CHUNK_CPU = 8
GRADIENT_CHUNK_ACCELERATOR = 512


@dataclasses.dataclass(frozen=True)
class ChunkedGradient:
    """A batched gradient function: ``(x, run, tables, vectors, cn) -> (values, jacobian,
    metrics)`` computed as the closed loop's batches are (``closed_loop.run_chunked``: one fixed
    chunk size, chunks dealt over the devices), so a point's numbers do not depend on its
    batch. ``program`` is the jitted chunk, ``(tables, vectors, x, run, cn)``."""

    program: Any

    def __call__(self, x, run, tables, vectors, cn, devices=None):
        devices = batch_devices() if devices is None else tuple(devices)
        cpu = jax.default_backend() == "cpu"
        size = GRADIENT_CHUNK_CPU if cpu else GRADIENT_CHUNK_ACCELERATOR
        return run_chunked(self.program, (tables, vectors), (x, run, cn), devices, (size,))


def evaluate(
    config: SimConfig,
    points: dict[str, Any],
    *,
    coords: dict[str, str] | None = None,
    quantities: tuple[str, ...] = ("objective",),
    objective: Objective = DEFAULT_OBJECTIVE,
    mode: str = "auto",
    base: dict[str, Any] | None = None,
) -> GradResult:
    """Values and Jacobian at ``points`` (name -> value, scalars or ``(N,)`` arrays: a batch).

    ``coords``: name -> ``"log"`` (default) or ``"linear"``; ``base``: other run parameters
    (concrete; arrays ``(N,)`` for a batch)."""
    check_precision()
    names = tuple(points)
    coords = tuple((coords or {}).get(n, "log") for n in names)
    for c in coords:
        if c not in COORDS:
            raise ConfigError(f"coordinates must be one of {COORDS}, got {c!r}")
    vals = [np.asarray(points[n], np.float64) for n in names]
    batched = any(v.ndim for v in vals)
    if batched:
        n_b = max(v.size for v in vals)
        vals = [np.broadcast_to(v.reshape(-1), (n_b,)) if v.ndim else np.full(n_b, v) for v in vals]
    p = np.stack(vals, -1)
    x = jnp.asarray(to_coords(p, coords))
    over = dict(base or {})
    if batched:
        over = {k: np.broadcast_to(np.asarray(v), (n_b,)) for k, v in over.items()}
        for n, v in zip(names, vals, strict=True):
            over[n] = v
        run = default_params(config, **over)
        run = run._replace(**{
            k: jnp.broadcast_to(v, (n_b,)) for k, v in run._asdict().items() if jnp.ndim(v) == 0
        })  # fmt: skip
    else:
        chosen = {n: float(v) for n, v in zip(names, vals, strict=True)}
        run = default_params(config, **over, **chosen)
    s = structure(config)
    tables, vectors, cn = inputs(config, run)
    fn = gradient_function(s, names, coords, tuple(quantities), objective, mode, batched)
    v, j, m = fn(x, run, tables, vectors, cn)
    return GradResult(
        v, j, m, tuple(quantities), names, coords, choose_mode(len(names), len(quantities), mode)
    )
