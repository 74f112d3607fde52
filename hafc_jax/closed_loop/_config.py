"""Simulation configuration: one frozen, validated pydantic object read from TOML.

``SimConfig`` is what a user writes. The closed loop splits it in two (docs/design.md): the
static ``Structure`` (``closed_loop.structure``: what fixes shapes and code paths, the jit cache
key) and the numeric ``RunParams``/``Params`` (every number, traced: a new value never
recompiles). The validation rules of every run parameter live in ``hafc_jax.parameters``.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_validator

from .. import parameters as names
from .._textfile import loads_toml, read_text
from ..laws import LAWS
from ..plant import PLANTS

Vec3 = tuple[float, float, float]
DEG = math.pi / 180.0
DAMAGE_CASES = names.DAMAGE_CASES
TROPOPAUSE_FT = names.TROPOPAUSE_FT
_INF_WORDS = {"inf", "+inf", "-inf", "infinity", "+infinity", "-infinity", "nan"}


class ConfigError(ValueError):
    """A bad configuration (unknown key, bad value): one line."""


# run parameters that are config keys as they are (the per-axis groups are vectors here)
_CONFIG_RUN_KEYS = frozenset(
    f for f in names.RUN_FIELD_NAMES if not any(f in g for g in names.AXIS_GROUPS.values())
)


PlantName = Literal[tuple(PLANTS)]  # the config's plant: a key of plant.PLANTS


def _plants_with(trait: str) -> str:
    """The plants with ``trait``, for a message: 'linear' (or 'a' or 'b')."""
    return " or ".join(f"'{n}'" for n, cls in PLANTS.items() if getattr(cls, trait))


def _declared_keys() -> tuple[dict[str, str], dict[str, Any]]:
    """The annotations and defaults of the config keys that parameters.py declares."""
    ann, default = {}, {}
    for f in names.RUN_FIELDS:
        stem = names.GROUP_OF.get(f.name)
        if stem is None:
            ann[f.name], default[f.name] = ("int" if f.integer else "float"), f.default
        elif stem not in ann:
            ann[stem] = "Vec3"
            default[stem] = tuple(names.FIELDS[m].default for m in names.AXIS_GROUPS[stem])
    shapes = {3: "Vec3", 2: "tuple[float, float]", None: "tuple[float, ...]"}
    for v in names.VECTORS:
        ann[v.name], default[v.name] = shapes[v.length], tuple(v.default)
    return ann, default


RUN_ANNOTATIONS, RUN_DEFAULTS = _declared_keys()


class SimConfig(BaseModel):
    """Everything static of one simulation (units: s, rad, rad/s; see docs/controller.md)."""

    # JSON keeps inf/nan as the strings "Infinity"/"NaN" (pe_window_s = (0, inf) by default);
    # the validators read them (and "inf") back as floats
    model_config = ConfigDict(frozen=True, extra="forbid", ser_json_inf_nan="strings")

    # plant
    plant: PlantName = "linear"  # a name of plant.PLANTS
    linear_model: Literal["gtm", "nasa_synthetic"] = "gtm"  # source of the linear plant
    inversion_model: Literal["nominal", "true"] = "nominal"  # 'true': linear plant only (tests)
    # integration
    dt: float = 0.01
    duration_s: float = 20.0
    save_every: int = 5
    controller: Literal["continuous", "sampled"] = "continuous"
    checkpoint: bool = False
    # laws: ``laws`` names them (hafc_jax/laws/registry.py); when it is empty (the default),
    # the keys before it, ``direct`` and ``indirect``, do (``law_names``)
    laws: tuple[str, ...] = ()
    direct: bool = False
    indirect: Literal["none", "lyapunov", "rls"] = "none"
    indirect_basis: Literal["auto", "reduced", "gtm"] = "auto"
    # command, actuators, sensors
    command: Literal["doublet", "multisine"] = "doublet"
    actuator: Literal["ideal", "first_order"] = "first_order"
    delay_max_s: float = 0.2
    accel_estimate: Literal["ideal", "filter"] = "ideal"
    # Dryden turbulence on the GTM's air data (aircraft/turbulence.py), intensity
    # turbulence_w20_kt; "none": the program has no gust states at all
    turbulence: Literal["none", "dryden"] = "none"
    # every run parameter and vector of numbers, with its default: generated from its one
    # declaration (hafc_jax/parameters.py, RUN_FIELDS and VECTORS). A per-axis group is one key,
    # its stem (gamma, mu, lam, eta: one number sets the three axes; kp, ki, ref_a: three)
    __annotations__.update(RUN_ANNOTATIONS)
    vars().update(RUN_DEFAULTS)

    @model_validator(mode="before")
    @classmethod
    def _strict_numbers(cls, data: Any) -> Any:
        """No string-to-number coercion ("4" is not 4); "inf"/"nan" words only where a float
        may be infinite (JSON writes inf as "Infinity")."""
        if not isinstance(data, dict):
            return data
        word = data.get("turbulence_w20_kt")
        if isinstance(word, str) and word in names.TURBULENCE_KT:  # light, moderate, severe
            data = {**data, "turbulence_w20_kt": names.TURBULENCE_KT[word]}
        for key, value in data.items():
            field = cls.model_fields.get(key)
            if field is None:
                continue
            ann = str(field.annotation)
            numeric = any(t in ann for t in ("float", "int", "Vec3", "tuple")) and "str" not in ann
            items = value if isinstance(value, list | tuple) else [value]
            for v in items:
                if isinstance(v, bool) and "bool" not in ann:
                    raise ValueError(f"{key!r} must be a number, got {v!r}")
                if numeric and isinstance(v, str) and v.strip().lower() not in _INF_WORDS:
                    raise ValueError(f"{key!r} must be a number, got the string {v!r}")
            if key in names.INT_FIELDS + ("save_every",) and isinstance(value, float):
                raise ValueError(f"{key!r} must be an integer, got {value!r}")
        return data

    @field_validator("dt", "duration_s", "delay_max_s")
    @classmethod
    def _positive(cls, v: float) -> float:
        if not (v > 0 and math.isfinite(v)):  # also refuses nan
            raise ValueError("must be finite and > 0")
        return v

    @field_validator("kp", "ki", "ref_a", "position_limit", "rate_limit", "multisine_freqs_hz")
    @classmethod
    def _positive_vec(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if not all(x > 0 and math.isfinite(x) for x in v):
            raise ValueError("every entry must be finite and > 0")
        return v

    @field_validator(*names.LEARNING_GROUPS, mode="before")
    @classmethod
    def _one_or_three(cls, v):
        """A learning rate given as one number is the same on the three axes."""
        return (v, v, v) if isinstance(v, int | float) and not isinstance(v, bool) else v

    @field_validator(*names.LEARNING_GROUPS)
    @classmethod
    def _learning_vec(cls, v: Vec3, info) -> Vec3:
        for member, x in zip(names.AXIS_GROUPS[info.field_name], v, strict=True):
            err = names.rule_error(member, x)
            if err:
                raise ValueError(f"{member} {err}")
        return v

    @field_validator("multisine_amplitude")
    @classmethod
    def _finite_vec(cls, v: Vec3) -> Vec3:
        if not all(math.isfinite(x) for x in v):
            raise ValueError("every entry must be finite")
        return v

    @field_validator(*(f for f in names.RUN_FIELD_NAMES if f in _CONFIG_RUN_KEYS))
    @classmethod
    def _run_parameter(cls, v, info):
        err = names.rule_error(info.field_name, v)
        if err:
            raise ValueError(err)
        return v

    @field_validator("laws")
    @classmethod
    def _known_laws(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        for name in v:
            if name not in LAWS:
                close = difflib.get_close_matches(name, list(LAWS), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ValueError(f"unknown adaptive law {name!r}{hint}; known: {', '.join(LAWS)}")
        if len(set(v)) != len(v):
            raise ValueError(f"a law is named twice in {list(v)}")
        return v

    @field_validator("save_every")
    @classmethod
    def _save(cls, v: int) -> int:
        if v < 1:
            raise ValueError("must be >= 1")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> SimConfig:
        plant = PLANTS[self.plant]  # what it allows: its traits (plant/base.py), not its name
        if self.inversion_model == "true" and not plant.exact_model:
            raise ValueError(
                f"inversion_model = 'true' needs plant = {_plants_with('exact_model')}"
            )
        if self.turbulence == "dryden" and not plant.gusts:
            raise ValueError(
                f"turbulence = 'dryden' needs plant = {_plants_with('gusts')} (gusts act on its"
                " aero)"
            )
        lo, hi = names.TURBULENCE_ALTITUDE_FT
        if self.turbulence == "dryden" and not lo <= self.altitude_ft <= hi:
            raise ValueError(
                f"turbulence = 'dryden' is implemented for altitude_ft in [{lo:g}, {hi:g}] (the "
                f"standard's low-altitude model), got {self.altitude_ft:g}"
            )
        if self.turbulence == "none" and self.turbulence_w20_kt > 0:
            raise ValueError(
                "turbulence_w20_kt > 0 needs turbulence = 'dryden' (the program has no gusts)"
            )
        if self.delay_s > self.delay_max_s:
            raise ValueError(f"delay_s {self.delay_s} exceeds delay_max_s {self.delay_max_s}")
        if self.n_steps == 0:
            raise ValueError(
                f"duration_s {self.duration_s} is shorter than one step (dt = {self.dt})"
            )
        if abs(self.n_steps * self.dt - self.duration_s) > 1e-9 * max(self.duration_s, 1.0):
            raise ValueError(
                f"duration_s {self.duration_s} is not a whole number of steps of dt = {self.dt}"
                f" (nearest: {self.n_steps * self.dt:g})"
            )
        t0, t1 = self.pe_window_s
        if not (0.0 <= t0 < t1 and t0 < self.duration_s):
            raise ValueError(
                f"pe_window_s {self.pe_window_s} must satisfy 0 <= t0 < t1 and t0 < duration_s"
                f" ({self.duration_s})"
            )
        return self

    # derived, static
    @property
    def n_steps(self) -> int:
        """round(duration_s / dt); all of them run (the last history block may be shorter)."""
        return int(round(self.duration_s / self.dt))

    @property
    def n_saved(self) -> int:
        """History length: one sample every save_every steps, from t = 0 (ceil)."""
        return -(-self.n_steps // self.save_every)

    @property
    def meets_eq9(self) -> bool:
        """Ki >= Kp^2 / 4 on every axis (Eq. (9): real error-dynamics roots, at least critically
        damped). A design guide, not enforced: the sweeps' synthetic-plant cases use others."""
        return all(ki >= kp * kp / 4.0 for kp, ki in zip(self.kp, self.ki, strict=True))

    @property
    def law_names(self) -> tuple[str, ...]:
        """The adaptive laws the loop runs, by registry name: ``laws`` when not empty, else the
        earlier keys (``direct = true`` is ``"direct"``, ``indirect = "rls"`` is ``"rls"``,
        ``indirect = "lyapunov"`` is ``"lyapunov"``; the direct law first)."""
        if self.laws:
            return tuple(self.laws)
        return (("direct",) if self.direct else ()) + (
            (self.indirect,) if self.indirect != "none" else ()
        )

    @property
    def basis(self) -> str:
        if self.indirect_basis != "auto":
            return self.indirect_basis
        return PLANTS[self.plant].indirect_basis

    @property
    def delay_buffer_len(self) -> int:
        return int(math.ceil(self.delay_max_s / self.dt)) + 2

    def run_value(self, name: str) -> float | int:
        """The config's default of run parameter ``name`` (kp_q reads kp[1], ...)."""
        for stem, group in names.AXIS_GROUPS.items():
            if name in group:
                return getattr(self, stem)[group.index(name)]
        return getattr(self, name)


def _parse_value(text: str) -> Any:
    try:
        return loads_toml(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """['key=value', ...] -> {key: value}; values parsed as TOML (bare words as strings)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r} is not key=value")
        out[key.strip()] = _parse_value(value.strip())
    return out


def _format_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"]) or "config"
    if err["type"] == "extra_forbidden":
        known = list(SimConfig.model_fields) + [k for g in names.AXIS_GROUPS.values() for k in g]
        close = difflib.get_close_matches(loc, known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return f"unknown config key {loc!r}{hint}"
    msg = err["msg"].removeprefix("Value error, ")
    if not err["loc"]:  # a model-level check: its input is the whole config, leave it out
        return f"bad config: {msg}"
    got = "" if "got" in msg else f" (got {err.get('input')!r})"
    return f"bad value for {loc!r}: {msg}{got}"


def _per_axis_keys(values: dict[str, Any]) -> dict[str, Any]:
    """kp_p = 5 sets kp[0] (likewise ki_*, ref_a_*, gamma_*, ...), over the vector's value or
    default."""
    out = dict(values)
    for stem, group in names.AXIS_GROUPS.items():
        for i, key in enumerate(group):
            if key in out:
                base = out.get(stem, SimConfig.model_fields[stem].default)
                if stem in names.LEARNING_GROUPS and isinstance(base, int | float):
                    base = (base, base, base)
                if not isinstance(base, list | tuple) or len(base) != 3:
                    break  # the vector itself is bad: pydantic reports it
                vec = list(base)
                vec[i] = out.pop(key)
                out[stem] = tuple(vec)
    return out


def make_config(values: dict[str, Any]) -> SimConfig:
    """Validate a dict into a SimConfig, raising ConfigError with one line. Keys may be table
    paths (``learning.gamma``: the table name is ignored) and per-axis gains (``kp_q``)."""
    values = {k.rpartition(".")[2]: v for k, v in values.items()}
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    values = _per_axis_keys(values)
    try:
        return SimConfig(**values)
    except ValidationError as exc:
        raise ConfigError(_format_error(exc)) from None


def find_config(path: str | Path) -> Path:
    """A config path as the sweep specs resolve theirs: as given (absolute, or from the working
    directory), then from the package's checkout (``configs/x.toml`` from any directory), then
    the package's own ``configs/``. FileNotFoundError (one line) where none exists."""
    p = Path(path)
    if p.is_absolute() or p.is_file():
        return p
    pkg = Path(__file__).resolve().parents[1]  # hafc_jax/
    for c in (pkg.parent / p, pkg / p, pkg / "configs" / p.name):
        if c.is_file():
            return c
    raise FileNotFoundError(
        f"config not found: {p} (looked in the working directory and in the package)"
    )


def load_config(
    path: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    *,
    parse_strings: bool = True,
) -> SimConfig:
    """Read a TOML config (flat keys; tables are flattened, their names ignored) and apply
    ``overrides`` ({key: value}; with ``parse_strings`` a string value is parsed as TOML, so
    ``{"gamma": "1e2"}`` is 100.0; values that are already typed, as from ``parse_overrides``
    or a spec's [overrides], pass ``parse_strings=False`` so that ``"4"`` stays a string and is
    refused where a number is due)."""
    values: dict[str, Any] = {}
    if path is not None:
        path = find_config(path)
        try:
            data = loads_toml(read_text(path, "config", ConfigError))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML: {exc}") from None
        for key, val in data.items():
            if isinstance(val, dict):  # [section] tables group keys for the reader only
                values.update(val)
            else:
                values[key] = val
    for key, val in (overrides or {}).items():
        values[key] = _parse_value(val) if isinstance(val, str) and parse_strings else val
    return make_config(values)
