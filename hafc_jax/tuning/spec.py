"""The tune spec: a TOML file with a base config, overrides and a ``[tune]`` table.

::

    name = "tune_direct"
    base = "configs/gtm_damaged_wing.toml"

    [overrides]                     # closed_loop.load_config(base, overrides)
    duration_s = 10.0

    [tune]
    optimizer = "adam"              # optax methods: any optax optimiser by name (adam, sgd,
                                    # adamw, lion, ...)
    learning_rate = 0.05            # a fraction of the box (in the coordinates) per step
    schedule = "cosine"             # or "constant": cosine decay to final_fraction * rate
    final_fraction = 0.1
    clip = 0.0                      # > 0: optax.clip_by_global_norm(clip) before the optimiser
    steps = 30
    patience = 0                    # > 0: stop when the best feasible J has not improved by
                                    # more than tol (relative) for this many iterations
    tol = 1e-3
    starts = 2                      # random starts in the box (seed), or give `start` lists
    seed = 0
    method = "sqp"                  # trust-region SQP: projection onto the linearised
                                    # constraints, BFGS (tuning/sqp.py; the optax keys unused),
                                    # or "augmented_lagrangian" / "penalty" (optax, tuner.py)
    penalty = 10.0                  # rho, on constraints normalised to their limits (sqp:
                                    # the initial weight of its exact-penalty merit)
    multiplier_every = 3            # augmented Lagrangian: multiplier update period (steps)
    trust_radius = 0.1              # sqp: initial trust radius (a fraction of the box)
    trust_max = 0.3                 # sqp: largest trust radius
    trust_min = 1e-3                # sqp: a start is converged below this radius
    backoff = 1e-3                  # sqp: aim at g = -backoff (normalised) inside each
                                    # linearised constraint
    verify = 3                      # > 0: with min_delay_margin_s, check the converged best by
                                    # one run with that pure delay (closed_loop.divergence's
                                    # divergence test); if it is not stable, raise the
                                    # predicted margin's limit by verify_step and go on; once
                                    # a raised limit holds, bisect the bracket once (its
                                    # midpoint; a failure there keeps the verified answer);
                                    # at most this many checks (tuner.next_limit). Unset:
                                    # 3 where the horizon holds the check's windows (doublet
                                    # end + 4.5 s), else 0 with a one-line note (safe by
                                    # default; verify = 0 turns it off)
    verify_step = 0.05              # relative raise of the limit after a failed check
    scan = 0                        # > 0: initial design, scan^n forward runs (one batch) at
                                    # the cell centres of the box choose the starts (instead
                                    # of `start` lists / random starts)
    log_objective = true            # descend ln J (J spans decades)
    mode = "auto"                   # gradient mode: auto | forward | reverse
    map = 0                         # > 0: an n x n objective map (2 parameters) for the plot
    check_iterations = 6            # bisection steps of the simulated delay margin (0: none)
    reduce = "mean"                 # with [scenarios]: the objective over them, mean | max |
                                    # softmax | cvar (tuning/scenarios.py)
    temperature = 0.1               # softmax: in units of ln J (the power mean of exponent 1/T)
    cvar_level = 0.8                # cvar: the mean of the worst 1 - level of the weight
    predictor = "paper"             # what min_delay_margin_s constrains: the paper's per-axis
                                    # analysis (pitch, plant input), or "closed_loop": one delay
                                    # on all surfaces of the aircraft's linearised loop
                                    # (tuning/closed_loop.py; with it only max_hf_fraction
                                    # besides, and only learning parameters tuned)

    [tune.parameters]               # run parameters (hafc_jax.parameters), in order
    gamma = {bounds = [10.0, 3e4], coords = "log", start = [100.0, 3000.0]}
    mu = {bounds = [0.0, 0.05], coords = "linear"}

    [tune.objective]                # tuning.Objective
    ise_weights = [0.0, 1.0, 0.0]
    divergence_penalty = 1.0

    [tune.constraints]              # any of these
    min_delay_margin_s = 0.08       # predicted, pitch axis, at the plant input
    min_phase_margin_deg = 30.0
    max_hf_fraction = 0.2
    min_delay_margin_p_s = 0.05     # roll and yaw (also min_phase_margin_p_deg, _r_deg)
    min_delay_margin_r_s = 0.05

    [scenarios]                     # optional (scenario_set.py): one design for all of
    damage_case = [0, 4]            # them; constraints at every scenario, the objective
    eas_kt = [80.0, 100.0]          # reduced by `reduce`, the checks run at every scenario
"""

from __future__ import annotations

import difflib
import math
import tomllib
import typing
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

from .. import parameters as pnames
from .._textfile import loads_toml, read_text
from ..scenario_set import ScenarioError, ScenarioSet, parse_scenarios
from .objective import Objective

CONSTRAINTS = {
    # name: (quantity, sense): "min" -> g = 1 - q / limit <= 0, "max" -> g = q / limit - 1 <= 0
    "min_delay_margin_s": ("delay_margin_s", "min"),
    "min_phase_margin_deg": ("phase_margin_deg", "min"),
    "max_hf_fraction": ("hf_fraction", "max"),
    # the roll and yaw axes' (per-axis rates: each axis' loop needs its own margin); with
    # either, the checks by simulation watch that axis' rate error too
    "min_delay_margin_p_s": ("delay_margin_p_s", "min"),
    "min_delay_margin_r_s": ("delay_margin_r_s", "min"),
    "min_phase_margin_p_deg": ("phase_margin_p_deg", "min"),
    "min_phase_margin_r_deg": ("phase_margin_r_deg", "min"),
}


# predictor = "closed_loop": the constraints it changes (their quantity), and the ones it keeps
CLOSED_LOOP = {"min_delay_margin_s": "aircraft_delay_margin_s"}
CLOSED_LOOP_KEEPS = ("max_hf_fraction",)
# run parameters the linearised loop reads besides the couplings (not tunable against it)
CLOSED_LOOP_FIXED = (
    *pnames.AXIS_GROUPS["kp"], *pnames.AXIS_GROUPS["ki"], "kp", "ki", "inversion_floor",
    "actuator_tau_s", "delay_s", "eas_kt", "altitude_ft", "damage_case",
)  # fmt: skip


def violation(values, limit: float, sense: str):
    """The normalised constraint ``g <= 0`` (feasible): ``1 - q / limit`` for "min",
    ``q / limit - 1`` for "max": the tuner's form (``tuner.normalised_constraints``), so the
    figures' and the report's feasibility is the tuner's to the last bit."""
    return 1.0 - values / limit if sense == "min" else values / limit - 1.0


def limits_in_use(constraints, limits, verify: dict | None) -> dict:
    """A tune file's limits after verification: its spec's (``constraints``, ``limits``) with
    those ``verify`` (the file's ``verify`` record, or None) moved."""
    return {**dict(zip(map(str, constraints), limits, strict=True)),
            **(verify or {}).get("limits", {})}  # fmt: skip


def feasible_under(quantities, status, names: list[str], limits: dict, predictor: str = "paper"):
    """Which iterates are feasible under ``limits`` (name -> limit; the ones in use after
    verification): status ok and every constraint's ``violation`` <= 0. ``quantities``
    ``(..., k)`` in the order of ``names`` (a tune file's ``quantities``); NumPy, for the
    figures and the report."""
    import numpy as np

    ok = np.asarray(status) == 0
    q = np.asarray(quantities, np.float64)
    for name, lim in limits.items():
        quantity, sense = constraint_quantity(name, predictor)
        with np.errstate(invalid="ignore"):
            ok = ok & (violation(q[..., list(names).index(quantity)], lim, sense) <= 0)
    return ok


def constraint_quantity(name: str, predictor: str = "paper") -> tuple[str, str]:
    """``(quantity, sense)`` of the constraint ``name`` under ``predictor``."""
    q, sense = CONSTRAINTS[name]
    if predictor == "closed_loop":
        q = CLOSED_LOOP.get(name, q)
    return q, sense


def predictor_of(quantities) -> str:
    """The predictor a tune file's quantities were computed with."""
    return "closed_loop" if any(q in quantities for q in CLOSED_LOOP.values()) else "paper"


_OBJECTIVE_WEIGHTS = ("effort_weight", "hf_weight", "barrier_weight", "divergence_penalty")


class TuneSpecError(ValueError):
    """A tune spec that cannot be used (one line)."""


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ParamSpec(_Frozen):
    bounds: tuple[float, float]
    coords: Literal["log", "linear"] = "log"
    start: tuple[float, ...] = ()


class TuneTable(_Frozen):
    optimizer: str = "adam"
    learning_rate: float = 0.05
    schedule: Literal["cosine", "constant"] = "cosine"
    final_fraction: float = 0.1
    clip: float = 0.0
    steps: int = 30
    patience: int = 0
    tol: float = 1e-3
    starts: int = 2
    seed: int = 0
    method: Literal["sqp", "augmented_lagrangian", "penalty"] = "sqp"
    penalty: float = 10.0
    multiplier_every: int = 3
    trust_radius: float = 0.1
    trust_max: float = 0.3
    trust_min: float = 1e-3
    backoff: float = 1e-3
    verify: int | None = None  # None: tuner.verify_rounds' default
    verify_step: float = 0.05
    scan: int = 0
    log_objective: bool = True
    mode: Literal["auto", "forward", "reverse"] = "auto"
    map: int = 0
    check_iterations: int = 6
    reduce: Literal["mean", "max", "softmax", "cvar"] = "mean"
    temperature: float = 0.1
    cvar_level: float = 0.8
    predictor: Literal["paper", "closed_loop"] = "paper"
    parameters: dict[str, ParamSpec]
    objective: dict[str, Any] = {}
    constraints: dict[str, float] = {}

    @field_validator("constraints")
    @classmethod
    def _known(cls, v):
        for k, lim in v.items():
            if k not in CONSTRAINTS:
                raise ValueError(f"unknown constraint {k!r}; expected one of {tuple(CONSTRAINTS)}")
            if not lim > 0:
                raise ValueError(f"constraint {k} must be > 0, got {lim!r}")
        return v


class TuneSpec(_Frozen):
    name: str = "tune"
    description: str = ""
    base: str
    overrides: dict[str, Any] = {}
    tune: TuneTable
    scenarios: ScenarioSet | None = None
    source_toml: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.tune.parameters)

    @property
    def coords(self) -> tuple[str, ...]:
        return tuple(p.coords for p in self.tune.parameters.values())

    def objective(self) -> Objective:
        o = dict(self.tune.objective)
        try:
            if "ise_weights" in o:
                o["ise_weights"] = tuple(float(w) for w in o["ise_weights"])
            obj = Objective(**o)
        except (TypeError, ValueError) as exc:
            raise TuneSpecError(f"[tune.objective]: {exc}") from None
        # a plain dataclass: its numbers are checked here, not when a traced run meets them
        for k, v in (*((f"ise_weights[{i}]", w) for i, w in enumerate(obj.ise_weights)),
                     *((k, getattr(obj, k)) for k in _OBJECTIVE_WEIGHTS)):  # fmt: skip
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise TuneSpecError(f"[tune.objective]: {k} must be a finite number, got {v!r}")
        if len(obj.ise_weights) != 3:
            raise TuneSpecError("[tune.objective]: ise_weights takes 3 numbers (p, q, r)")
        return obj

    def quantities(self) -> tuple[str, ...]:
        extra = []
        for c in self.tune.constraints:
            q = constraint_quantity(c, self.tune.predictor)[0]
            if q not in extra:
                extra.append(q)
        return ("objective", *extra)


def _check(spec: TuneSpec) -> TuneSpec:
    t = spec.tune
    if not t.parameters:
        raise TuneSpecError("[tune.parameters] names no parameter")
    for name, p in t.parameters.items():
        if name not in pnames.FIELDS and name not in pnames.AXIS_GROUPS:
            raise TuneSpecError(f"[tune.parameters]: unknown run parameter {name!r}")
        lo, hi = p.bounds
        if not lo < hi:
            raise TuneSpecError(f"{name}: bounds must have lo < hi, got {p.bounds}")
        if p.coords == "log" and not lo > 0:
            raise TuneSpecError(f"{name}: log coordinates need bounds > 0, got {p.bounds}")
        if p.start and not all(lo <= s <= hi for s in p.start):
            raise TuneSpecError(f"{name}: start {p.start} outside the bounds {p.bounds}")
    n_starts = {len(p.start) for p in t.parameters.values() if p.start}
    if len(n_starts) > 1:
        raise TuneSpecError("[tune.parameters]: every start list must have the same length")
    if t.steps < 1 or t.starts < 1 or t.multiplier_every < 1:
        raise TuneSpecError("steps, starts and multiplier_every must be >= 1")
    if not 0 < t.trust_min <= t.trust_radius <= t.trust_max <= 1 or t.backoff < 0:
        raise TuneSpecError("need 0 < trust_min <= trust_radius <= trust_max <= 1, backoff >= 0")
    if (t.verify is not None and t.verify < 0) or not t.verify_step > 0:
        raise TuneSpecError("verify must be >= 0 and verify_step > 0")
    if t.scan < 0 or t.scan ** len(t.parameters) > 4096:
        raise TuneSpecError(f"scan must be >= 0 with scan^n <= 4096 points, got {t.scan}")
    if t.scan and n_starts:
        raise TuneSpecError("give either start lists or scan (which chooses the starts)")
    if t.scan and t.starts > t.scan ** len(t.parameters):
        raise TuneSpecError(f"scan = {t.scan} has fewer points than starts = {t.starts}")
    if t.predictor == "closed_loop":
        _check_closed_loop(t)
    import optax

    if not t.temperature > 0 or not 0.0 <= t.cvar_level <= 1.0:
        raise TuneSpecError("need temperature > 0 and 0 <= cvar_level <= 1")
    if not callable(getattr(optax, t.optimizer, None)):
        raise TuneSpecError(f"optimizer {t.optimizer!r} is not an optax optimiser")
    spec.objective()
    return spec


def _check_closed_loop(t: TuneTable) -> None:
    if "min_delay_margin_s" not in t.constraints:
        raise TuneSpecError('predictor = "closed_loop" constrains min_delay_margin_s: give it')
    other = [c for c in t.constraints if c not in (*CLOSED_LOOP, *CLOSED_LOOP_KEEPS)]
    if other:
        raise TuneSpecError(
            f'predictor = "closed_loop" offers min_delay_margin_s (one delay on all surfaces)'
            f" and {', '.join(CLOSED_LOOP_KEEPS)}, not {', '.join(other)}"
        )
    fixed = [n for n in t.parameters if n in CLOSED_LOOP_FIXED]
    if fixed:
        raise TuneSpecError(
            f'predictor = "closed_loop": {", ".join(fixed)} set the linearised loop itself; only'
            " learning parameters can be tuned against it"
        )


def parse_tune_spec(text: str, base_dir: Path | tuple[Path, ...] | None = None) -> TuneSpec:
    try:
        raw = loads_toml(text)
    except tomllib.TOMLDecodeError as exc:
        raise TuneSpecError(f"not valid TOML: {exc}") from None
    if "tune" not in raw:
        raise TuneSpecError("no [tune] table")
    if "source_toml" in raw:  # TuneSpec's own record of the text, not a key of the file
        raise TuneSpecError("unknown key 'source_toml'")
    base = raw.get("base")
    dirs = [base_dir] if isinstance(base_dir, Path) else list(base_dir or ())
    if isinstance(base, str) and not Path(base).is_absolute() and not Path(base).exists():
        cand = next((d / base for d in dirs if (d / base).exists()), None)
        if cand is not None:
            raw["base"] = str(cand)
    if "scenarios" in raw:  # one design for every scenario (tuning/scenarios.py)
        tuned = raw.get("tune", {}).get("parameters", {}) if isinstance(raw["tune"], dict) else {}
        try:
            raw["scenarios"] = parse_scenarios(raw["scenarios"], tuple(tuned))
        except ScenarioError as exc:
            why = str(exc).replace("a [grid] axis: sweep it in one of them", "tuned")
            raise TuneSpecError(why) from None
    try:
        spec = TuneSpec(**raw, source_toml=text)
    except ValidationError as exc:
        raise TuneSpecError(_format_error(exc)) from None
    return _check(spec)


def _format_error(exc: ValidationError) -> str:
    """One line; an unknown key names the keys of its table and the closest of them."""
    e = exc.errors()[0]
    loc = ".".join(str(x) for x in e["loc"])
    if e["type"] != "extra_forbidden":
        return f"{loc}: {e['msg']}"
    known = _keys_at(TuneSpec, e["loc"][:-1])
    close = difflib.get_close_matches(str(e["loc"][-1]), known, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    where = f"[{'.'.join(str(x) for x in e['loc'][:-1])}]" if len(e["loc"]) > 1 else "the spec"
    return f"unknown key '{loc}'{hint}; {where} takes: {', '.join(known)}"


def _keys_at(model: type[BaseModel], path) -> list[str]:
    """The field names of the model at ``path`` below ``model`` (through dict values)."""
    for part in path:
        field = model.model_fields.get(str(part))
        if field is None:
            return []
        ann = field.annotation
        if typing.get_origin(ann) is dict:
            ann = typing.get_args(ann)[1]
        if not (isinstance(ann, type) and issubclass(ann, BaseModel)):
            return []
        model = ann
    return [k for k in model.model_fields if k != "source_toml"]


def load_tune_spec(path: str | Path) -> TuneSpec:
    path = Path(path)
    # a relative base: from the working directory, else from the folders above the spec's
    # (a spec in sweeps/tune/ names configs/ of the repository)
    above = tuple(path.parents)[1:]
    return parse_tune_spec(read_text(path, "tune spec", TuneSpecError), base_dir=above)
