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


# a per-axis group (gamma_p, gamma_q, gamma_r) is one (3,) leaf named by its stem
LEARNING_LEAVES = tuple(
    dict.fromkeys(
        names.GROUP_OF.get(f.name, f.name) for f in names.RUN_FIELDS if f.group == "learning"
    )
)
Learning = NamedTuple(  # noqa: UP014 - the fields come from the one list in parameters.py
    "Learning", [(name, Array) for name in LEARNING_LEAVES]
)
Learning.__doc__ = (
    "The learning parameters of every law: gamma, mu (Eq. (15)), lam, eta (Eq. (17)), each"
    " (3,) (one per axis: p, q, r), r () (Eq. (18) normalisation / Eq. (23) R(0) = r I), then"
    " those the laws beyond the paper declare (hafc_jax/laws); each law reads its own"
    " (``Law.reads``)."
)


class Gains(NamedTuple):
    kp: Array  # (3,)
    ki: Array  # (3,)
    ref_a: Array  # (3,) reference-model bandwidths, rad/s
    direct_basis_gain: Array
    inversion_floor: Array  # relative to ||B*||_F


class Command(NamedTuple):
    doublet_amplitude: Array
    doublet_start_s: Array
    doublet_half_period_s: Array
    multisine_amplitude: Array  # (3,)
    multisine_freqs_hz: Array  # (k,)
    multisine_start_s: Array


class Actuation(NamedTuple):
    tau_s: Array
    position_limit: Array  # (3,) rad, symmetric
    rate_limit: Array  # (3,) rad/s
    accel_filter_tau_s: Array


class Disturbance(NamedTuple):
    delay_s: Array
    gyro_noise_std: Array
    seed: Array  # int32
    turbulence_w20_kt: Array  # Dryden W20, kt (read where the structure has turbulence)


class Bounds(NamedTuple):
    rate: Array
    angle: Array
    speed_fraction: Array
    weight: Array


class Monitor(NamedTuple):
    hf_cutoff_factor: Array
    pe_window: Array  # (2,) [start, end) s


class Damage(NamedTuple):
    case: Array  # int32
    onset_s: Array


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


class VectorLeaves(NamedTuple):
    """The config's numbers that are vectors, not run parameters (shared by a batch)."""

    position_limit: Array
    rate_limit: Array
    multisine_amplitude: Array
    multisine_freqs_hz: Array
    pe_window: Array


def vector_leaves(config: SimConfig) -> VectorLeaves:
    f = functools.partial(device_array, dtype=np.float64)
    return VectorLeaves(
        position_limit=f(config.position_limit),
        rate_limit=f(config.rate_limit),
        multisine_amplitude=f(config.multisine_amplitude),
        multisine_freqs_hz=f(config.multisine_freqs_hz),
        pe_window=f(config.pe_window_s),
    )


def to_params(run: RunParams, vectors: VectorLeaves, plant: Any, model: Any) -> Params:
    """The nested Params of one run (traceable; ``run`` leaves are scalars)."""
    r = run

    def axes(stem):
        return jnp.stack([getattr(r, k) for k in names.AXIS_GROUPS[stem]])

    return Params(
        learning=Learning(
            *(axes(f) if f in names.AXIS_GROUPS else getattr(r, f) for f in Learning._fields)
        ),
        gains=Gains(axes("kp"), axes("ki"), axes("ref_a"), r.direct_basis_gain, r.inversion_floor),
        command=Command(
            r.doublet_amplitude,
            r.doublet_start_s,
            r.doublet_half_period_s,
            vectors.multisine_amplitude,
            vectors.multisine_freqs_hz,
            r.multisine_start_s,
        ),  # fmt: skip
        actuation=Actuation(
            r.actuator_tau_s, vectors.position_limit, vectors.rate_limit, r.accel_filter_tau_s
        ),
        disturbance=Disturbance(r.delay_s, r.gyro_noise_std, r.seed, r.turbulence_w20_kt),
        bounds=Bounds(r.bound_rate, r.bound_angle, r.bound_speed_fraction, r.bound_weight),
        monitor=Monitor(r.hf_cutoff_factor, vectors.pe_window),
        damage=Damage(r.damage_case, r.damage_onset_s),
        plant=plant,
        model=model,
    )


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
