"""Sweep specification: a TOML file parsed into a frozen, validated object.

A spec names a base simulation configuration, optional overrides of it, and a grid over the
run parameters of ``hafc_jax.parameters`` (learning rates, per-axis gains ``kp_q``, command,
bounds, flight condition, damage case: the axis names are ``RunParams`` field names; ``kp``,
``ki`` and ``ref_a`` set all three axes at once)::

    name = "fig04_direct_gamma"
    description = "Direct law, mu = 0, Gamma over decades (Figs. 4-5)"
    base = "configs/gtm_damaged_wing.toml"
    zip = [["gamma", "mu"]]          # optional: axes that vary together (same length)

    [overrides]                      # passed to closed_loop.load_config(base, overrides)
    duration = 20.0

    [grid]                           # declaration order = axis order (first varies slowest)
    gamma = {logspace = [1, 4, 4], prepend = [0.0]}   # 0, 10, 100, 1e3, 1e4
    mu = [0.0, 0.1, 1.0, 10.0]
    eta = {linspace = [0.0, 1.0, 5]}
    seed = 0                         # a scalar is a one-value axis

    [scenarios]                      # optional: every grid point runs every scenario, one
    damage_case = [0, 4]             # more dimension, the last (scenario_set.py; its
    eas_kt = [80.0, 130.0]           # reductions: sweep/robust.py)

    [output]
    histories = true                 # store decimated time histories (false: metrics only)
    history_stride = 1               # keep every n-th saved sample on top of the config's own
    gradients = ["gamma", "mu"]      # optional: also store the objective J and dJ/dln(p) per
                                     # combination (hafc_jax/sweep/gradients.py, docs/hdf5.md)
    objective = {ise_weights = [0.0, 1.0, 0.0]}   # optional: J's terms (tuning.Objective keys,
                                     # as [tune.objective]; default: the pitch ISE + divergence)

    [[figure]]                       # optional: figures `hafc paper` draws from this sweep
    kind = "time"                    # time | weights | metric | heatmap | rootlocus
    file = "fig04_pitch_rate.png"

Axis values are a list of numbers, a scalar, ``{logspace = [a, b, n]}`` (``numpy.logspace``:
the ends are base-10 exponents) or ``{linspace = [a, b, n]}``; the generated forms take
``prepend``/``append`` lists (``prepend = [0.0]`` adds "no adaptation" to a decade sweep).
The grid is the cartesian product of its *dimensions*: every axis not named in ``zip`` is a
dimension of its own; every ``zip`` group is one dimension (named ``zip_<a>_<b>``) along which
its axes take their values together, at the position of the group's first-declared axis.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from .. import parameters as names
from .._textfile import loads_toml, read_text
from ..scenario_set import ScenarioError, ScenarioSet, parse_scenarios
from .errors import SpecError

# The run parameters (hafc_jax/parameters.py: one list for the spec, the closed loop, the
# files and the plots). The spec is validated before the closed loop (JAX) is imported.
KNOWN_AXES = names.RUN_FIELD_NAMES
INT_AXES = names.INT_FIELDS
FLOAT_AXES = names.FLOAT_FIELDS
# a grid axis named for a per-axis group (kp, gamma, ...) is one axis that sets its three members
GROUP_AXES = names.AXIS_GROUPS
DAMAGE_CASES = names.DAMAGE_CASES

_TOP_KEYS = (
    "name", "description", "base", "zip", "overrides", "grid", "scenarios", "output", "figure",
)  # fmt: skip


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Axis(_Frozen):
    """One grid axis: a run parameter (hafc_jax.parameters) and its values, in order."""

    name: str
    values: tuple[float, ...]
    integer: bool = False


class OutputSpec(_Frozen):
    histories: bool = True
    history_stride: int = 1
    # run parameters whose dJ/dln(p) the sweep stores (hafc_jax/sweep/gradients.py), and the
    # objective J's terms (tuning.Objective keyword arguments; {} = its defaults)
    gradients: tuple[str, ...] = ()
    objective: dict[str, Any] = {}


class FigureSpec(_Frozen):
    """A figure ``hafc paper`` draws from this sweep's file (see hafc_jax/plotting)."""

    kind: Literal["time", "weights", "metric", "heatmap", "rootlocus"]
    file: str
    title: str = ""
    component: str = "q"
    weights: Literal["direct", "indirect"] = "direct"
    metric: str = "ise:q"
    x: str = ""
    y: str = ""
    select: str = ""


class SweepSpec(_Frozen):
    name: str
    description: str = ""
    base: str
    overrides: dict[str, Any] = {}
    axes: tuple[Axis, ...]
    zip: tuple[tuple[str, ...], ...] = ()
    output: OutputSpec = OutputSpec()
    figures: tuple[FigureSpec, ...] = ()
    source_toml: str = ""
    # the [scenarios] table (scenario_set.py): its axes are the last of ``axes``, zipped
    scenarios: ScenarioSet | None = None

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def axis(self, name: str) -> Axis:
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)

    def with_overrides(self, extra: dict[str, Any]) -> SweepSpec:
        """A copy with ``extra`` merged over the spec's overrides (``--set`` on the CLI)."""
        if not extra:
            return self
        return self.model_copy(update={"overrides": {**self.overrides, **extra}})

    def identity(self) -> dict[str, Any]:
        """What fixes the results: everything but names, text and figure choices."""
        return {
            "base": self.base,
            "overrides": self.overrides,
            "axes": [a.model_dump() for a in self.axes],
            "zip": [list(g) for g in self.zip],
            "output": _output_identity(self.output),
        } | ({"scenarios": self.scenarios.model_dump()} if self.scenarios else {})


def _output_identity(output: OutputSpec) -> dict[str, Any]:
    """The output table's part of the identity; the gradient keys only when used, so the
    files of specs without them keep their hash (and stay resumable)."""
    d = output.model_dump()
    for k in ("gradients", "objective"):
        if not d[k]:
            del d[k]
    if "gradients" in d:
        d["gradients"] = list(d["gradients"])
    return d


def spec_hash(spec: SweepSpec, resolved_config_json: str = "") -> str:
    """sha256 over the spec's identity and the resolved base configuration (JSON text).

    Stored in the results file; ``--resume`` refuses a file whose hash differs, so a changed
    grid, override or base config file cannot be mixed into old results. The config is hashed
    as its parsed JSON with sorted keys: the order of the config's keys (``SimConfig``'s field
    order) does not count.
    """
    try:
        config: Any = json.loads(resolved_config_json) if resolved_config_json else ""
    except ValueError:
        config = resolved_config_json
    payload = json.dumps(
        {"spec": spec.identity(), "config": config},
        sort_keys=True,
        separators=(",", ":"),
        default=str,
    )
    return hashlib.sha256(payload.encode()).hexdigest()


def spec_difference(spec: SweepSpec, config_json: str, stored: dict) -> str:
    """What differs between a results file's spec and config (its ``spec_json`` and
    ``config_json`` attributes, ``stored``) and these, in words: the keys that ``--resume``
    refuses over, e.g. ``overrides.duration_s: 10.0 in the file, 6.0 now``; empty if nothing
    can be told (a file from another version)."""
    try:
        old_spec = SweepSpec.model_validate_json(stored["spec_json"]).identity()
        old_config = json.loads(stored["config_json"])
    except (KeyError, TypeError, ValueError):
        return ""
    diffs = _dict_diff(old_spec, spec.identity(), "") + _dict_diff(
        old_config, json.loads(config_json), "config "
    )
    if not diffs:
        return ""
    shown = "; ".join(diffs[:4]) + (f"; and {len(diffs) - 4} more" if len(diffs) > 4 else "")
    return f"was made with other settings: {shown}"


def _dict_diff(old: Any, new: Any, where: str) -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            sub = f"{where}{'.' if where and not where.endswith(' ') else ''}{k}"
            if k not in old:
                out.append(f"{sub}: not in the file, {_short(new[k])} now")
            elif k not in new:
                out.append(f"{sub}: {_short(old[k])} in the file, not set now")
            else:
                out += _dict_diff(old[k], new[k], sub)
        return out
    if old != new:
        return [f"{where}: {_short(old)} in the file, {_short(new)} now"]
    return []


def _short(v: Any) -> str:
    text = json.dumps(v, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def _fail(where: str, msg: str) -> SpecError:
    return SpecError(f"{where}: {msg}" if where else msg)


def _number(x: Any, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise _fail(where, f"expected a number, got {x!r}")
    if not math.isfinite(float(x)):
        raise _fail(where, f"value {x!r} is not finite")
    return float(x)


def _count(x: Any, where: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < 1:
        raise _fail(where, f"the number of points must be an integer >= 1, got {x!r}")
    return int(x)


def _axis_values(name: str, raw: Any, where: str) -> tuple[float, ...]:
    import numpy as np

    w = f"{where}grid.{name}"
    if isinstance(raw, dict):
        kinds = [k for k in ("logspace", "linspace") if k in raw]
        extra = set(raw) - {"logspace", "linspace", "prepend", "append"}
        if extra:
            raise _fail(
                w, f"unknown key(s) {sorted(extra)} (use logspace, linspace, prepend, append)"
            )
        if len(kinds) != 1:
            raise _fail(w, "give exactly one of {logspace = [a, b, n]} or {linspace = [a, b, n]}")
        kind = kinds[0]
        triple = raw[kind]
        if not isinstance(triple, list) or len(triple) != 3:
            raise _fail(w, f"{kind} takes [start, stop, n], got {triple!r}")
        a, b = _number(triple[0], w), _number(triple[1], w)
        n = _count(triple[2], w)
        gen = np.logspace(a, b, n) if kind == "logspace" else np.linspace(a, b, n)
        pre = raw.get("prepend", [])
        post = raw.get("append", [])
        for part, label in ((pre, "prepend"), (post, "append")):
            if not isinstance(part, list):
                raise _fail(w, f"{label} must be a list of numbers, got {part!r}")
        values = (
            [_number(v, w) for v in pre] + [float(v) for v in gen] + [_number(v, w) for v in post]
        )
    elif isinstance(raw, list):
        values = [_number(v, w) for v in raw]
    else:
        values = [_number(raw, w)]
    if not values:
        raise _fail(w, "axis is empty")
    if name in INT_AXES and any(not math.isfinite(v) or v != int(v) for v in values):
        raise _fail(w, f"values must be integers, got {values!r}")
    if name == "damage_case":
        bad = [int(v) for v in values if int(v) not in DAMAGE_CASES]
        if bad:
            raise _fail(w, f"{names.DAMAGE_CASE_TEXT}, got {bad}")
    for v in values:  # the one rule of this parameter (config, --set and grid alike)
        err = names.rule_error(name, int(v) if name in INT_AXES else v)
        if err:
            raise _fail(w, f"values {err}" if err.startswith("must") else err)
    return tuple(values)


def _unknown_axis(name: str, where: str, known: tuple[str, ...]) -> SpecError:
    close = difflib.get_close_matches(name, known, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return _fail(where, f"unknown grid axis '{name}'{hint}; known axes: {', '.join(known)}")


def parse_spec(data: dict[str, Any], *, where: str = "", source_toml: str = "") -> SweepSpec:
    """Validate a parsed TOML mapping into a :class:`SweepSpec` (errors: one-line SpecError)."""
    prefix = f"{where}: " if where else ""
    _check_top_keys(data, prefix)
    groups = data.get("zip", [])
    if not isinstance(groups, list) or any(not isinstance(g, list) for g in groups):
        raise SpecError(
            f'{prefix}zip must be a list of lists of axis names, e.g. [["gamma", "mu"]]'
        )
    groups = [list(g) for g in groups]
    axes = _grid_axes(data["grid"], where, prefix)
    scenarios = None
    if "scenarios" in data:  # one more dimension, the last: every design point runs them all
        try:
            scenarios = parse_scenarios(data["scenarios"], tuple(a.name for a in axes))
        except ScenarioError as exc:
            raise SpecError(f"{prefix}{exc}") from None
        for name, vals in zip(scenarios.axes, scenarios.values, strict=True):
            integer = names.field_of(name).integer
            axes.append(Axis(name=name, values=vals, integer=integer))
        if len(scenarios.axes) > 1:
            groups.append(list(scenarios.axes))
    zipped = _check_zip_groups(groups, axes, prefix)
    _check_no_duplicates(groups, axes, zipped, prefix)
    overrides = data.get("overrides", {})
    if not isinstance(overrides, dict):
        raise SpecError(f"{prefix}[overrides] must be a table")
    figures = data.get("figure", [])
    if not isinstance(figures, list):
        raise SpecError(f"{prefix}figure must be an array of tables ([[figure]])")
    output = _output(data.get("output", {}), prefix)
    figs = tuple(_validated(FigureSpec, f, f"{prefix}figure[{i}]") for i, f in enumerate(figures))
    return SweepSpec(
        name=data["name"],
        description=str(data.get("description", "")),
        base=data["base"],
        overrides=overrides,
        axes=tuple(axes),
        zip=tuple(tuple(g) for g in groups),
        output=output,
        figures=figs,
        source_toml=source_toml,
        scenarios=scenarios,
    )


def _check_top_keys(data: dict[str, Any], prefix: str) -> None:
    unknown = set(data) - set(_TOP_KEYS)
    if unknown:
        raise SpecError(
            f"{prefix}unknown key(s) {sorted(unknown)}; allowed: {', '.join(_TOP_KEYS)}"
        )
    for key in ("name", "base"):
        if key not in data:
            raise SpecError(f"{prefix}missing required key '{key}'")
        if not isinstance(data[key], str) or not data[key]:
            raise SpecError(f"{prefix}'{key}' must be a non-empty string")
    grid = data.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise SpecError(f"{prefix}missing or empty [grid] table (give at least one axis)")


def _grid_axes(grid: dict[str, Any], where: str, prefix: str) -> list[Axis]:
    axes = []
    for name, raw in grid.items():
        if name in GROUP_AXES:  # kp = [...]: one axis; each run's kp_p, kp_q, kp_r take it
            members = GROUP_AXES[name]
            clash = [m for m in members if m in grid]
            if clash:
                raise SpecError(f"{prefix}grid.{name} and grid.{clash[0]} both set {clash[0]}")
            axes.append(Axis(name=name, values=_axis_values(members[0], raw, prefix)))
            continue
        if name not in KNOWN_AXES:
            raise _unknown_axis(name, where, KNOWN_AXES + tuple(GROUP_AXES))
        axes.append(
            Axis(name=name, values=_axis_values(name, raw, prefix), integer=name in INT_AXES)
        )
    return axes


def _check_zip_groups(groups: list[list], axes: list[Axis], prefix: str) -> set[str]:
    """Each zip group names two or more axes of the grid, of one length, in no other group;
    returns the zipped axes."""
    seen: set[str] = set()
    lengths = {a.name: len(a.values) for a in axes}
    for g in groups:
        if len(g) < 2:
            raise SpecError(f"{prefix}zip group {g!r} needs at least two axes")
        for n in g:
            if not isinstance(n, str) or n not in lengths:
                raise SpecError(f"{prefix}zip group {g!r} names '{n}', which is not a [grid] axis")
            if n in seen:
                raise SpecError(f"{prefix}axis '{n}' appears in more than one zip group")
            seen.add(n)
        if len({lengths[n] for n in g}) != 1:
            sizes = ", ".join(f"{n}: {lengths[n]}" for n in g)
            raise SpecError(f"{prefix}zipped axes must have the same length ({sizes})")
    return seen


def _check_no_duplicates(groups, axes: list[Axis], zipped: set[str], prefix: str) -> None:
    """Duplicate values would make two identical combinations: checked per grid dimension
    (a zipped axis may repeat a value as long as the tuples differ)."""
    by_name = {a.name: a.values for a in axes}
    for dim in [g for g in groups] + [[a.name] for a in axes if a.name not in zipped]:
        tuples = list(zip(*(by_name[n] for n in dim), strict=True))
        if len(set(tuples)) != len(tuples):
            dup = sorted({t for t in tuples if tuples.count(t) > 1})
            dup_txt = [d[0] for d in dup] if len(dim) == 1 else dup
            name = dim[0] if len(dim) == 1 else "zip " + "+".join(dim)
            raise SpecError(f"{prefix}grid.{name}: duplicate values {dup_txt}")


def _output(raw, prefix: str) -> OutputSpec:
    output = _validated(OutputSpec, raw, f"{prefix}output")
    if output.history_stride < 1:
        raise SpecError(f"{prefix}output.history_stride must be >= 1")
    if output.gradients or output.objective:
        from .gradients import check_gradient_names

        try:
            check_gradient_names(output.gradients, output.objective)
        except SpecError as exc:
            raise SpecError(f"{prefix}{exc}") from None
    return output


def check_against_config(spec: SweepSpec, config) -> None:
    """Grid values the resolved base config cannot honour (one-line SpecError).

    - ``delay_s`` above the config's ``delay_max_s``: the delay buffer is sized for it and
      would silently clip a longer delay.

    Every other run parameter, the flight condition and the damage case included, is a number
    of the run: each run is trimmed at its own condition (closed_loop._numbers). Configs
    without these fields (test doubles) are not checked.
    """
    names_ = spec.axis_names
    delay_max = getattr(config, "delay_max_s", None)
    if "delay_s" in names_ and delay_max is not None:
        top = max(spec.axis("delay_s").values)
        if top > delay_max:
            raise SpecError(
                f"grid.delay_s: value {top:g} exceeds the base config's delay_max_s = "
                f"{delay_max:g} (the delay buffer would clip it; raise delay_max_s in "
                "[overrides])"
            )


def _validated(model, raw, where: str):
    if not isinstance(raw, dict):
        raise SpecError(f"{where} must be a table")
    try:
        return model(**raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"])
        raise SpecError(f"{where}.{loc}: {err['msg']}") from None


def loads_spec(text: str, *, where: str = "") -> SweepSpec:
    """A sweep spec from its TOML text (``where`` names it in errors: a ``SpecError``)."""
    try:
        data = loads_toml(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{where + ': ' if where else ''}invalid TOML: {exc}") from None
    return parse_spec(data, where=where, source_toml=text)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec file."""
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"sweep spec not found: {path}")
    return loads_spec(read_text(path, "sweep spec", SpecError), where=str(path))


# The README's main-job command (`hafc sweep` with no argument, hafc_jax/cli/_default_job.py)
# runs two sweeps on the damaged GTM (configs/gtm_damaged_wing.toml, dt = 10 ms):
# DEFAULT_SPEC_TOML, the paper's Fig. 4 curves (direct law, mu = 0, Gamma over decades incl. no
# adaptation, with histories, the config's 20 s), and DEFAULT_MAP_TOML, a Gamma x mu map of
# 32 x 32 = 1024 combinations over 10 s (the doublet, 1-5 s, and 5 s after: half the cost, so
# that the job stays under 3 minutes on a shared 2-core machine), metrics only (a small file),
# which `hafc analyze`'s analysis then covers.
DEFAULT_SPEC_TOML = """\
name = "default_fig04_direct_gamma"
description = "Paper Fig. 4-5: direct adaptive law, mu = 0, Gamma over decades incl. none"
base = "configs/gtm_damaged_wing.toml"

[overrides]
direct = true
indirect = "none"

[grid]
gamma = {logspace = [1, 4, 4], prepend = [0.0]}
mu = 0.0

[output]
histories = true

[[figure]]
kind = "time"
file = "default_pitch_rate.png"
title = "Pitch rate, direct adaptive law (mu = 0)"

[[figure]]
kind = "weights"
file = "default_weights.png"
"""
# Gamma = 0 and 10^1..10^4 in tenths of a decade; mu = 0 and 10^-2..10^0 in fifteenths of a
# decade: 32 x 32 = 1024 combinations, four chunks of 256 (none padded). Gamma mu stays <= 1e4,
# where RK4 at dt = 10 ms still resolves the e-modification's rate Gamma mu sup||e'Pb||
# (at Gamma = 1e4, mu = 10 it diverges numerically at 10 ms, not at 1 ms).
DEFAULT_MAP_TOML = """\
name = "default_map_direct_gamma_mu"
description = "Gamma x mu map of the direct law with e-modification on the damaged GTM"
base = "configs/gtm_damaged_wing.toml"

[overrides]
direct = true
indirect = "none"
duration_s = 10.0

[grid]
gamma = {logspace = [1, 4, 31], prepend = [0.0]}
mu = {logspace = [-2, 0, 31], prepend = [0.0]}

[output]
histories = false
"""
DEFAULT_OUTPUT = "out/default_sweep.h5"
# The delay margin the main job's "best combination" must keep: the analysis' predicted margin
# at the plant input, pitch axis (analysis variable plant_delay_margin_s:q), in seconds.
DEFAULT_DELAY_MARGIN_S = 0.05


def default_spec() -> SweepSpec:
    """The main job's Fig. 4 curves (DEFAULT_SPEC_TOML)."""
    return loads_spec(DEFAULT_SPEC_TOML, where="<default sweep>")


def default_map_spec() -> SweepSpec:
    """The main job's Gamma x mu map (DEFAULT_MAP_TOML)."""
    return loads_spec(DEFAULT_MAP_TOML, where="<default map>")


def resolve_base(spec_base: str, spec_path: str | Path | None = None) -> Path:
    """Find a base config: as given (absolute or from the working directory), next to the
    spec or in its parent (sweeps/../configs), then in the installed package (hafc_jax/configs).
    """
    p = Path(spec_base)
    candidates = [p]
    if not p.is_absolute():
        if spec_path is not None:
            d = Path(spec_path).resolve().parent
            candidates += [d / p, d.parent / p]
        pkg = Path(__file__).resolve().parents[1]  # hafc_jax/
        candidates += [pkg / p, pkg / "configs" / p.name, pkg.parent / p]
    for c in candidates:
        if c.is_file():
            return c
    raise SpecError(
        f"base config '{spec_base}' not found (looked in the working directory, "
        "next to the spec, and in the package's configs/)"
    )
