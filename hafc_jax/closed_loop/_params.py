"""The numbers of a run: the flat ``RunParams`` and the nested ``Params`` pytree.

- ``RunParams`` (NamedTuple, one scalar leaf per field of ``hafc_jax.parameters.RUN_FIELDS``):
  what a user sets per run, sweeps, batches and differentiates. Float leaves are float64, the
  ``damage_case`` and ``seed`` leaves int32.
- ``Params`` (nested NamedTuples): everything numeric the step function reads, grouped by what
  owns it. ``to_params`` builds it from a ``RunParams``, the config's vector leaves
  (``VectorLeaves``) and the plant's numbers (``PlantNumbers``, from the flight condition by
  trim); it is traceable, so ``jax.grad`` and ``vmap`` reach every leaf.

Nothing here is static: the jit cache key is ``Structure`` alone (``_structure.py``).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .. import parameters as names
from ..host_arrays import device_array
from ._config import ConfigError, SimConfig

RunParams = NamedTuple(  # noqa: UP014 - the fields come from the one list in parameters.py
    "RunParams", [(f, Array) for f in names.RUN_FIELD_NAMES]
)
RunParams.__doc__ = (
    "Per-run scalars (every leaf an array ()): hafc_jax.parameters.RUN_FIELDS, in order. The "
    "sweep's grid axis names and the results file's param_* columns are these field names."
)
LearningParams = RunParams  # the name before the core split (issue 7); same fields and more


def _group(name: str, doc: str):
    """The NamedTuple of one of Params' groups, its leaves from ``parameters.PARAMS_GROUPS``."""
    cls = NamedTuple(name, [(leaf, Array) for leaf in names.PARAMS_GROUPS[name.lower()]])
    cls.__doc__ = f"{doc} Leaves: {', '.join(cls._fields)} (hafc_jax/parameters.py)."
    return cls


# Params' groups: generated from the declarations in parameters.py (a per-axis group, gamma_p,
# gamma_q, gamma_r, is one (3,) leaf named by its stem; a vector is the config's)
Learning = _group(
    "Learning",
    "The learning parameters of every law: gamma, mu (Eq. (15)), lam, eta (Eq. (17)), each"
    " (3,) (one per axis: p, q, r), r () (Eq. (18) normalisation / Eq. (23) R(0) = r I), then"
    " those the laws beyond the paper declare (hafc_jax/laws); each law reads its own"
    " (``Law.reads``).",
)
LEARNING_LEAVES = Learning._fields
Gains = _group("Gains", "PI gains (3,), reference-model bandwidths (3,) rad/s, basis gain, floor.")
Command = _group("Command", "The pilot's command: doublet and multisine.")
Actuation = _group("Actuation", "Actuators (position (3,) rad, rate (3,) rad/s) and filter.")
Disturbance = _group("Disturbance", "Delay, gyro noise, its seed (int32), Dryden W20 (kt).")
Bounds = _group("Bounds", "The divergence bounds.")
Monitor = _group("Monitor", "The metrics' settings (the PE window (2,) [start, end) s).")
Damage = _group("Damage", "The damage case (int32) and its onset (s).")


class Params(NamedTuple):
    """Every number of one run (a pytree: vmap any leaf, grad any float leaf)."""

    learning: Learning
    gains: Gains
    command: Command
    actuation: Actuation
    disturbance: Disturbance
    bounds: Bounds
    monitor: Monitor
    damage: Damage
    plant: Any  # the plant's numbers (plant/linear.py, plant/gtm.py), at the run's condition
    model: Any  # ControllerModel: the inversion's nominal model and basis scales


_GROUPS = {
    c.__name__.lower(): c
    for c in (Learning, Gains, Command, Actuation, Disturbance, Bounds, Monitor, Damage)
}

VectorLeaves = NamedTuple(  # noqa: UP014 - the fields come from parameters.VECTORS
    "VectorLeaves", [(v.leaf or v.name, Array) for v in names.VECTORS]
)
VectorLeaves.__doc__ = (
    "The config's numbers that are vectors, not run parameters (shared by a batch)."
)


def vector_leaves(config: SimConfig) -> VectorLeaves:
    f = functools.partial(device_array, dtype=np.float64)
    return VectorLeaves(*(f(getattr(config, v.name)) for v in names.VECTORS))


def to_params(run: RunParams, vectors: VectorLeaves, plant: Any, model: Any) -> Params:
    """The nested Params of one run (traceable; ``run`` leaves are scalars)."""

    def leaf(sources: tuple[str, ...]):
        if sources[0] in names.VECTOR_FIELDS:
            return getattr(vectors, names.VECTOR_FIELDS[sources[0]].leaf or sources[0])
        if len(sources) > 1:  # a per-axis group
            return jnp.stack([getattr(run, k) for k in sources])
        return getattr(run, sources[0])

    groups = {
        g: cls(*(leaf(src) for src in names.PARAMS_GROUPS[g].values()))
        for g, cls in _GROUPS.items()
    }
    return Params(**groups, plant=plant, model=model)


def _concrete(x) -> np.ndarray | None:
    """The value of ``x`` as NumPy, or None under a trace (jit / vmap / grad)."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def check_params(params: RunParams, config: SimConfig | None = None) -> RunParams:
    """Refuse concrete values that break a run parameter's rule (``hafc_jax.parameters``, the
    same rules the config and the sweep grid apply) and, given ``config``, a delay_s above its
    delay_max_s (the ring buffer would hold its oldest value), a turbulence intensity without
    the turbulence model and, with it, an altitude outside its range. Traced leaves are not
    checked."""
    for name, leaf in params._asdict().items():
        a = _concrete(leaf)
        if a is None or not a.size:
            continue
        integer = names.FIELDS[name].integer
        values = [int(v) if integer else float(v) for v in np.unique(a.ravel())]
        bad = [v for v in values if names.rule_error(name, v)]
        if bad and name == "damage_case":
            raise ConfigError(f"{names.DAMAGE_CASE_TEXT}, got {bad}")
        if bad:
            raise ConfigError(f"{name} {names.rule_error(name, bad[0])}")
    d = _concrete(params.delay_s)
    if config is not None and d is not None and d.size and np.max(d) > config.delay_max_s:
        raise ConfigError(
            f"delay_s {float(np.max(d))!r} exceeds delay_max_s {config.delay_max_s}"
            " (a static config key: raise it)"
        )
    w20 = _concrete(params.turbulence_w20_kt)
    if config is not None and config.turbulence == "none" and w20 is not None and np.any(w20 > 0):
        raise ConfigError(
            f"turbulence_w20_kt {float(np.max(w20))!r} > 0 needs turbulence = 'dryden' (the "
            "program has no gusts)"
        )
    h = _concrete(params.altitude_ft)
    lo, hi = names.TURBULENCE_ALTITUDE_FT
    if config is not None and config.turbulence == "dryden" and h is not None and h.size:
        out = h[(h < lo) | (h > hi)]
        if out.size:
            raise ConfigError(
                f"altitude_ft {float(out[0])!r} is outside [{lo:g}, {hi:g}] ft, where the Dryden "
                "model is implemented (turbulence = 'dryden')"
            )
    return params


def _dtype(name: str):
    return jnp.int32 if names.FIELDS[name].integer else jnp.float64


def expand_axis_groups(values: dict[str, Any]) -> dict[str, Any]:
    """``kp=v`` (likewise ki, ref_a, gamma, mu, lam, eta) sets kp_p, kp_q, kp_r; a per-axis key
    wins over it."""
    out = dict(values)
    for stem, group in names.AXIS_GROUPS.items():
        if stem in out:
            v = out.pop(stem)
            for i, key in enumerate(group):
                comp = v[i] if isinstance(v, list | tuple) else v
                out.setdefault(key, comp)
    return out


def default_params(config: SimConfig, **overrides: Any) -> RunParams:
    """The config's run parameters as arrays; keyword overrides (scalars or arrays) by field
    name (``kp=...`` sets all three axes), checked where concrete."""
    overrides = expand_axis_groups(overrides)
    unknown = set(overrides) - set(RunParams._fields)
    if unknown:
        raise ConfigError(f"unknown run parameter(s): {', '.join(sorted(unknown))}")
    # under a trace (an override is a tracer) the other leaves are NumPy constants of the
    # trace: a device_put there would make them tracers too (the flight condition and the
    # damage case then "traced" although only a learning rate was)
    traced = any(isinstance(v, jax.core.Tracer) for v in jax.tree.leaves(overrides))
    vals = {}
    for name in RunParams._fields:
        v = overrides.get(name, config.run_value(name))
        if names.FIELDS[name].integer:
            v = _integral(name, v)
        if traced and not isinstance(v, jax.core.Tracer):
            vals[name] = np.asarray(v, _dtype(name))
        else:
            vals[name] = device_array(v, _dtype(name))
    return check_params(RunParams(**vals), config)


def _integral(name: str, v):
    """An integer field's value, refused (not truncated) when it is not a whole number or does
    not fit int32."""
    a = _concrete(v)
    if a is None:
        return v
    a = np.asarray(a)
    if a.dtype.kind == "f" and not np.all(np.isfinite(a) & (a == np.round(a))):
        bad = a[~(np.isfinite(a) & (a == np.round(a)))].ravel()[0]
        raise ConfigError(f"{name} must be an integer, got {float(bad)!r}")
    if a.size and (np.min(a) < np.iinfo(np.int32).min or np.max(a) > np.iinfo(np.int32).max):
        raise ConfigError(f"{name} must fit a 32-bit integer, got {a.ravel()[0]!r}")
    return a


def _stack(leaves):
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        return jnp.stack(leaves)
    return device_array(np.stack(leaves))


def stack_params(params: list[RunParams], config: SimConfig | None = None) -> RunParams:
    """Stack single-run params into a batch (leading axis), checked by ``check_params``
    (delay_s against delay_max_s only given ``config``)."""
    # concrete leaves stacked in NumPy (exact; no small JAX program compiled per shape), then
    # one transfer; traced ones by jnp.stack
    stacked = RunParams(*(_stack(leaves) for leaves in zip(*params, strict=True)))
    return check_params(stacked, config)
