"""The names of the engine, in one place: every per-run number, its unit, symbol and rule.

A *run parameter* is a scalar that each run of a batch may have its own value of: the learning
rates, the PI gains and the reference model per axis, the command, the actuator time constant,
the disturbances, the divergence bounds, the metric settings, and the flight condition. They are
the fields of ``hafc_jax.closed_loop.RunParams`` (in this order), the axis names of a sweep grid,
the ``param_*`` columns of a results file, and the keys ``--set`` and the config TOML accept.

This module imports neither JAX nor NumPy, so that the sweep spec, the CLI and the readers can
use it without starting JAX. The closed loop, the sweep spec, the plotting labels and the CLI all
read their names, symbols and validation rules from here.
"""

from __future__ import annotations

import dataclasses
import math

from ._fields import ALTITUDE as ALTITUDE
from ._fields import DAMAGE as DAMAGE
from ._fields import FINITE as FINITE
from ._fields import INTEGER as INTEGER
from ._fields import NONNEGATIVE as NONNEGATIVE
from ._fields import POSITIVE as POSITIVE
from ._fields import Field as Field
from ._fields import Vector as Vector
from .laws.registry import LAW_FIELDS
from .metrics.history import HISTORY as _HISTORY
from .metrics.registry import METRICS as OBSERVED

# 0 is the undamaged aircraft, 1..6 NASA's damage cases (hafc_jax/data/gtm_t2/README.md).
DAMAGE_CASES = range(0, 7)
DAMAGE_CASE_TEXT = "damage cases are 0 (undamaged) to 6"
AXES = ("p", "q", "r")  # roll, pitch and yaw rate: the per-axis suffixes of kp_p, ...
SURFACES = ("aileron", "elevator", "rudder")
TROPOPAUSE_FT = 36089.0  # the atmosphere model is the troposphere's (aircraft/atmosphere.py)

# a run's status (closed_loop.Metrics.status; -1 in a results file: not run yet)
STATUS_NAMES = {0: "ok", 1: "diverged", 2: "non-finite", 3: "trim failed"}

# every per-run metric (closed_loop.Metrics' fields, declared by its observer in hafc_jax/metrics/):
# (units, long name), as the results files label their datasets (CF ``units``, ``long_name``;
# "1": dimensionless)
METRICS = {m.name: (m.units, m.long_name) for m in OBSERVED.values()}
# every history output (closed_loop.History's fields, hafc_jax/metrics/history.py): (units, long
# name), as the results files label their history_* datasets
HISTORY_OUTPUTS = {o.name: (o.units, o.long_name) for o in _HISTORY}


def _axes(stem, group, rule, unit, symbol, label, default) -> list[Field]:
    return [
        Field(f"{stem}_{a}", group, rule, unit, f"{symbol}_{a}", f"{label} ({a} axis)",
              default=default)
        for a in AXES
    ]  # fmt: skip


# Dryden turbulence intensities by name (MIL-F-8785C: the wind speed at 20 ft, W20, in kt)
TURBULENCE_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
# the altitudes its low-altitude scale lengths and intensities hold for (aircraft/turbulence.py)
TURBULENCE_ALTITUDE_FT = (10.0, 1000.0)

DEG = math.pi / 180.0
# the GTM T2's surface actuators: first-order lag, rate and position limits [aileron, elevator,
# rudder] (the position limits NASA's trim bounds, the lag and rate ours: why, in
# hafc_jax/aircraft/actuators.py, which reads them here; docs/aircraft.md)
ACTUATOR_TAU_S = 0.025
RATE_LIMIT_RAD_S = (150.0 * DEG,) * 3
POSITION_LIMIT_RAD = (20.0 * DEG, 30.0 * DEG, 30.0 * DEG)  # symmetric: lower = -upper

# Every run parameter, declared once (its default is the config's): in this order the fields
# of closed_loop.RunParams, the config keys, the Params leaves of each group
RUN_FIELDS: tuple[Field, ...] = (
    # learning rates (Eqs. (15), (17)-(18), (22)-(23)), per axis: the direct weights' and the
    # indirect estimates' column of each axis has its own (docs/controller.md, "Per-axis rates")
    *_axes("gamma", "learning", NONNEGATIVE, "", "Γ", "direct learning rate", 0.0),
    *_axes("mu", "learning", NONNEGATIVE, "", "μ", "e-modification", 0.0),
    *_axes("lam", "learning", NONNEGATIVE, "", "Λ", "Lyapunov indirect learning rate", 0.0),
    *_axes("eta", "learning", NONNEGATIVE, "", "η", "indirect e-modification", 0.0),
    # one number: the RLS covariance belongs to the regressor Theta that the three axes share
    Field("r", "learning", NONNEGATIVE, "", "R", "normalisation / RLS initial covariance"),
    # the learning parameters that the laws beyond the paper bring (hafc_jax/laws/registry.py)
    *LAW_FIELDS,
    # PI gains and the reference model (Eqs. (5), (6), (9))
    *_axes("kp", "gains", POSITIVE, "1/s", "K_p", "proportional gain", 3.0),
    *_axes("ki", "gains", POSITIVE, "1/s^2", "K_i", "integral gain", 3.0),
    *_axes("ref_a", "gains", POSITIVE, "rad/s", "a", "reference-model bandwidth", 2.0),
    # docs/controller.md, "Bases and their scaling"
    Field("direct_basis_gain", "gains", POSITIVE, "", "k_β", "overall factor on beta_d",
          default=0.3),
    Field("inversion_floor", "gains", NONNEGATIVE, "", "ε_inv", "Tikhonov floor / ||B*||_F",
          default=1e-5),
    # command
    Field("doublet_amplitude", "command", FINITE, "rad/s", "q_cmd", "doublet amplitude",
          default=0.05),
    Field("doublet_start_s", "command", NONNEGATIVE, "s", "t_0", "doublet start", default=1.0),
    Field("doublet_half_period_s", "command", POSITIVE, "s", "T/2", "doublet half period",
          default=2.0),
    Field("multisine_start_s", "command", NONNEGATIVE, "s", "t_ms", "multisine start",
          default=0.5),
    # actuators and sensors
    Field("actuator_tau_s", "actuation", POSITIVE, "s", "τ", "actuator time constant",
          default=ACTUATOR_TAU_S, leaf="tau_s"),
    Field("accel_filter_tau_s", "actuation", POSITIVE, "s", "τ_f", "rate-derivative filter",
          default=0.02),
    # disturbances
    Field("delay_s", "disturbance", NONNEGATIVE, "s", "delay (s)", "transport delay"),
    Field("gyro_noise_std", "disturbance", NONNEGATIVE, "rad/s", "gyro noise σ", "gyro noise"),
    Field("seed", "disturbance", INTEGER, "", "seed", "noise seed", integer=True, default=0),
    Field(
        "turbulence_w20_kt",
        "disturbance",
        NONNEGATIVE,
        "kt",
        "W20",
        "Dryden turbulence: wind speed at 20 ft (15 light, 30 moderate, 45 severe)",
    ),
    # divergence bounds
    Field("bound_rate", "bounds", POSITIVE, "rad/s", "|ω|max", "rate bound", default=5.0,
          leaf="rate"),
    Field("bound_angle", "bounds", POSITIVE, "rad", "|Δα|max", "alpha/beta deviation bound",
          default=0.7, leaf="angle"),
    Field("bound_speed_fraction", "bounds", POSITIVE, "", "|ΔV|/V0 max", "speed bound",
          default=0.5, leaf="speed_fraction"),
    Field("bound_weight", "bounds", POSITIVE, "", "||W||max", "weight-norm bound", default=1e6,
          leaf="weight"),
    # metrics
    Field("hf_cutoff_factor", "monitor", POSITIVE, "", "k_HF", "HF cutoff / a_q", default=5.0),
    # flight condition (the plant's numbers follow from it by trim) and damage
    Field("eas_kt", "condition", POSITIVE, "kt", "EAS", "equivalent airspeed", default=90.0),
    Field("altitude_ft", "condition", ALTITUDE, "ft", "h", "altitude", default=300.0),
    Field("damage_case", "damage", DAMAGE, "", "damage case", "damage case", integer=True,
          default=4, leaf="case"),
    Field("damage_onset_s", "damage", FINITE, "s", "t_dmg", "damage onset", leaf="onset_s"),
)  # fmt: skip

# The config's vectors of numbers (shared by a batch): their one declaration
VECTORS: tuple[Vector, ...] = (
    Vector("multisine_amplitude", "command", "rad/s", "multisine amplitude per axis",
           "each finite", (0.05, 0.05, 0.05)),
    Vector("multisine_freqs_hz", "command", "Hz",
           "multisine frequencies (their number fixes the structure)", "each finite, > 0",
           (0.1, 0.23, 0.41, 0.67), length=None),
    Vector("position_limit", "actuation", "rad",
           "surface position limits [aileron, elevator, rudder] (symmetric)", "each finite, > 0",
           POSITION_LIMIT_RAD),
    Vector("rate_limit", "actuation", "rad/s", "surface rate limits", "each finite, > 0",
           RATE_LIMIT_RAD_S),
    Vector("pe_window_s", "monitor", "s",
           "window [t0, t1) of the persistent-excitation levels (Eqs. (29), (30), (62))",
           "0 <= t0 < t1, t0 < duration_s; t1 may be inf", (0.0, math.inf), length=2,
           leaf="pe_window"),
)  # fmt: skip
FIELDS: dict[str, Field] = {f.name: f for f in RUN_FIELDS}
RUN_FIELD_NAMES = tuple(FIELDS)
INT_FIELDS = tuple(f.name for f in RUN_FIELDS if f.integer)
FLOAT_FIELDS = tuple(f.name for f in RUN_FIELDS if not f.integer)
# the fields that decide the plant's numbers (trim, linearisation) of a run
CONDITION_FIELDS = ("eas_kt", "altitude_ft", "damage_case")
# per-axis groups: a grid axis or --set key with the stem sets all three axes
LEARNING_GROUPS = ("gamma", "mu", "lam", "eta")
AXIS_GROUPS = {
    stem: tuple(f"{stem}_{a}" for a in AXES) for stem in (*LEARNING_GROUPS, "kp", "ki", "ref_a")
}
GROUP_OF = {member: stem for stem, group in AXIS_GROUPS.items() for member in group}
VECTOR_FIELDS: dict[str, Vector] = {v.name: v for v in VECTORS}


def _params_groups() -> dict[str, dict[str, tuple[str, ...]]]:
    groups: dict[str, dict[str, list[str]]] = {}
    for f in RUN_FIELDS:
        if f.group != "condition":  # eas_kt, altitude_ft: trimmed, not read by the step
            leaf = GROUP_OF.get(f.name) or f.leaf or f.name
            groups.setdefault(f.group, {}).setdefault(leaf, []).append(f.name)
    for v in VECTORS:
        groups.setdefault(v.group, {})[v.leaf or v.name] = [v.name]
    return {g: {leaf: tuple(src) for leaf, src in leaves.items()} for g, leaves in groups.items()}


# closed_loop.Params' groups of numbers (learning, gains, command, ...), each {leaf: the run
# fields (a per-axis group: its three members, stacked) or the vector it is made of}
PARAMS_GROUPS = _params_groups()


def field_of(name: str) -> Field:
    """The ``Field`` of a run parameter, or of a per-axis group's stem (``gamma``: the group's
    rule, unit and symbol, with the label of its members less the axis)."""
    if name in FIELDS:
        return FIELDS[name]
    if name in AXIS_GROUPS:
        f = FIELDS[AXIS_GROUPS[name][0]]
        label = f.label.removesuffix(" (p axis)")
        return dataclasses.replace(f, name=name, symbol=f.symbol.removesuffix("_p"), label=label)
    raise KeyError(name)


# the analysis' persistent-excitation levels (Eqs. (29), (30), (62))
ANALYSIS_SYMBOLS = {"alpha0": "α0", "alpha1": "α1", "gamma_pe": "γ"}


def symbol(name: str) -> str:
    """The paper's symbol of a run parameter or PE level (the name itself when there is none)."""
    if name in FIELDS or name in AXIS_GROUPS:
        return field_of(name).symbol
    return ANALYSIS_SYMBOLS.get(name, name)


def rule_error(name: str, value) -> str | None:
    """Why ``value`` (a Python number) is not allowed for run parameter ``name``, or None.

    The one statement of every parameter's rule: config keys, ``--set``, grid axes and concrete
    Python-API values are all checked here (``closed_loop.check_params`` applies it to arrays).
    """
    f = FIELDS[name]
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"must be a number, got {value!r}"
    if f.integer or f.rule in (INTEGER, DAMAGE):
        if isinstance(value, float) and not (math.isfinite(value) and value == int(value)):
            return f"must be an integer, got {value!r}"
        if f.rule == DAMAGE and int(value) not in DAMAGE_CASES:
            return f"{DAMAGE_CASE_TEXT}, got {value!r}"
        if not -(2**31) <= int(value) < 2**31:
            return f"must fit a 32-bit integer, got {value!r}"
        return None
    if not math.isfinite(value):
        return f"must be finite, got {value!r}"
    if f.rule == NONNEGATIVE and not value >= 0:
        return f"must be >= 0, got {value!r}"
    if f.rule == POSITIVE and not value > 0:
        return f"must be > 0, got {value!r}"
    if f.rule == ALTITUDE and not 0.0 <= value < TROPOPAUSE_FT:
        return f"must lie in the troposphere, 0 <= altitude_ft < {TROPOPAUSE_FT:g}, got {value!r}"
    return None
