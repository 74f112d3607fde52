"""The config reference, docs/config.md, generated from the pydantic ``SimConfig`` model and the
run-parameter registry ``hafc_jax.parameters`` (every key: type, unit, default, allowed values,
what it is, whether it recompiles). ``tests/test_workflow_config.py`` checks that the file equals
what :func:`render` writes, and that every key has a description here.

Regenerate: ``python -m hafc_jax.docs_config`` (writes docs/config.md of the checkout).
"""

from __future__ import annotations

import math
import types
import typing
from pathlib import Path

from . import parameters as names
from .laws import LAWS

# Sections in the order of the config files' [tables] (a table name is for the reader only:
# `learning.gamma` and `gamma` are the same key): first the keys that are not declared in
# parameters.py (the structure's), then, by GROUP_SECTION, the run parameters and vectors that
# are (in their declaration order; a per-axis group by its stem: gamma sets gamma_p, ...)
SECTIONS = {
    "plant": ("plant", "linear_model", "inversion_model"),
    "integration": ("dt", "duration_s", "save_every", "controller", "checkpoint"),
    "laws": ("laws", "direct", "indirect", "indirect_basis"),
    "gains": (),
    "command": ("command",),
    "actuators": ("actuator", "delay_max_s"),
    "sensors and disturbances": ("accel_estimate", "turbulence"),
    "bounds": (),
    "metrics": (),
    "learning": (),
}
GROUP_SECTION = {
    "condition": "plant", "damage": "plant", "gains": "gains", "command": "command",
    "actuation": "actuators", "disturbance": "sensors and disturbances", "bounds": "bounds",
    "monitor": "metrics", "learning": "learning",
}  # fmt: skip


def section_keys() -> dict[str, tuple[str, ...]]:
    """Every config key by section, in the order docs/config.md lists them."""
    out = {s: list(keys) for s, keys in SECTIONS.items()}
    for f in names.RUN_FIELDS:
        key = names.GROUP_OF.get(f.name, f.name)
        if key not in out[GROUP_SECTION[f.group]]:
            out[GROUP_SECTION[f.group]].append(key)
    for v in names.VECTORS:
        out[GROUP_SECTION[v.group]].append(v.name)
    return {s: tuple(keys) for s, keys in out.items()}


# Keys that are not run parameters: (unit, what it is, allowed values beyond the type).
OTHER = {
    "plant": ("", "truth model, a plant of hafc_jax.plant.PLANTS (docs/controller.md, "
              "\"Plants\"): the linear rate plant of Eq. (1), the nonlinear GTM T2, ...", ""),
    "linear_model": ("", "source of the linear plant: the GTM's own linearisation at the "
                     "condition, or NASA's quoted nominal model with synthetic damage", ""),
    "inversion_model": ("", "model the dynamic inversion uses: the nominal one, or the true "
                        "one (linear plant only; for tests)", "'true' needs plant = 'linear'"),
    "dt": ("s", "integration step (RK4)", "finite, > 0"),
    "duration_s": ("s", "horizon of a run", "finite, > 0, a whole number of steps of dt"),
    "save_every": ("", "history decimation: one saved sample every n steps", "integer >= 1"),
    "controller": ("", "controller in continuous time (inside the RK4 stages), or sampled: "
                   "evaluated once a step at t_k, its command held over the step", ""),
    "checkpoint": ("", "rematerialise the scan's steps under jax.grad (memory for time)", ""),
    "laws": ("", "the adaptive laws by name (hafc_jax/laws/registry.py); when not empty it "
             "replaces direct and indirect, which otherwise name them (the keys before it, "
             "still read)",
             "names of " + ", ".join(f"'{n}'" for n in LAWS)),
    "direct": ("", "the direct adaptive law (15) on (read when laws is not given: the law "
               "'direct')", ""),
    "indirect": ("", "indirect law: none, the Lyapunov law (17)-(18), or RLS (22)-(24) (read "
                 "when laws is not given: the law 'lyapunov' or 'rls')", ""),
    "indirect_basis": ("", "basis of the indirect law: auto (reduced on the linear plant, the "
                       "paper's GTM basis on the GTM), reduced, gtm", ""),
    "command": ("", "pitch-rate doublet, or a three-axis multisine", ""),
    "actuator": ("", "ideal surfaces or first-order actuators with position and rate limits", ""),
    "delay_max_s": ("s", "longest transport delay the delay buffer holds", "finite, > 0, >= "
                    "delay_s"),
    "accel_estimate": ("", "angular acceleration for the laws: ideal (the true one) or a "
                       "first-order derivative filter", ""),
    "turbulence": ("", "none, or Dryden turbulence (MIL-F-8785C) on the GTM's aerodynamics, "
                   "intensity turbulence_w20_kt (docs/aircraft.md)",
                   "'dryden' needs plant = 'gtm' and altitude_ft in [10, 1000]"),
}  # fmt: skip

_RULES = {
    names.NONNEGATIVE: "finite, >= 0",
    names.POSITIVE: "finite, > 0",
    names.FINITE: "finite",
    names.INTEGER: "32-bit integer",
    names.DAMAGE: "integer 0 (undamaged) .. 6",
    names.ALTITUDE: f"0 <= h < {names.TROPOPAUSE_FT:g} (troposphere)",
}


def _type(annotation) -> tuple[str, str]:
    """(type text, allowed choices) of a SimConfig annotation."""
    origin = typing.get_origin(annotation)
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if origin is types.UnionType and len(args) == 1:  # ``X | None``: a key that may be absent
        return _type(args[0])
    if origin is typing.Literal:
        choices = typing.get_args(annotation)
        return "string", " \\| ".join(f"`{c!r}`".replace("'", '"') for c in choices)
    if origin is tuple:
        args = typing.get_args(annotation)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {args[0].__name__}", ""
        return f"list of {len(args)} {args[0].__name__}", ""
    return getattr(annotation, "__name__", str(annotation)), ""


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        if math.isinf(v):
            return "inf"
        return f"{v:.6g}"
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def rows() -> list[dict[str, str]]:
    """One row per SimConfig key: section, key, type, unit, default, allowed, description,
    structure (whether a new value recompiles)."""
    from .closed_loop import STRUCTURE_KEYS, SimConfig

    static = {k.split(" ")[0] for k in STRUCTURE_KEYS}
    fields = SimConfig.model_fields
    sections = section_keys()
    placed = [k for keys in sections.values() for k in keys]
    missing = sorted(set(fields) - set(placed))
    if missing:
        raise KeyError(f"config keys without a section in hafc_jax/docs_config.py: {missing}")
    out = []
    for section, keys in sections.items():
        for key in keys:
            f = fields[key]
            typ, choices = _type(f.annotation)
            if key in names.FIELDS or key in names.AXIS_GROUPS:
                p = names.field_of(key)
                unit, what, allowed = p.unit, p.label, _RULES[p.rule]
                if p.symbol not in (key, p.label):
                    what = f"{what} ({p.symbol})"
                if key in names.AXIS_GROUPS:
                    members = ", ".join(names.AXIS_GROUPS[key])
                    one = ": one number sets the three" if key in names.LEARNING_GROUPS else ""
                    what = f"{what} per axis [p, q, r]{one} (also {members})"
                    allowed = f"each {allowed}"
            elif key in names.VECTOR_FIELDS:
                v = names.VECTOR_FIELDS[key]
                unit, what, allowed = v.unit, v.label, v.allowed
            elif key in OTHER:
                unit, what, allowed = OTHER[key]
            else:
                raise KeyError(f"config key {key!r} has no description in hafc_jax/docs_config.py")
            out.append(
                {
                    "section": section,
                    "key": key,
                    "type": typ,
                    "unit": unit,
                    "default": _fmt(f.default),
                    "allowed": choices or allowed,
                    "what": what,
                    "static": "yes" if key in static else "",
                }
            )
    return out


HEADER = """\
# Config reference

Generated by `python -m hafc_jax.docs_config` from the pydantic model
`hafc_jax.closed_loop.SimConfig` and the run-parameter registry `hafc_jax/parameters.py`; do
not edit by hand (`tests/test_workflow_config.py` fails when this file and the generator
differ).

A config is a TOML file of flat keys; `[tables]` group them for the reader and their names are
ignored, so `--set learning.gamma=100` and `--set gamma=100` are the same. An unknown key is an
error that names the nearest known one. Per-axis keys `kp_p`, `kp_q`, `kp_r` (likewise `ki_*`,
`ref_a_*`) set one entry of `kp` (`ki`, `ref_a`). Units are the package's: s, rad, rad/s, ft, kt
(docs/design.md). Numbers are strict: `"4"` is not 4.

*Run parameter*: also a sweep-grid axis, a batch (`vmap`) axis and a `jax.grad` input; a new
value never recompiles. *Recompiles*: the key is part of the static `Structure` (the jit cache
key, `closed_loop.STRUCTURE_KEYS`; for `multisine_freqs_hz` only its length).
"""


def render() -> str:
    """The text of docs/config.md."""
    lines = [HEADER]
    current = None
    for r in rows():
        if r["section"] != current:
            current = r["section"]
            lines += [
                "",
                f"## {current}",
                "",
                "| key | type | unit | default | allowed | what | run parameter | recompiles |",
                "|---|---|---|---|---|---|---|---|",
            ]
        run = "yes" if r["key"] in names.FIELDS or r["key"] in names.AXIS_GROUPS else ""
        cells = [f"`{r['key']}`", r["type"], r["unit"], f"`{r['default']}`", r["allowed"],
                 r["what"], run, r["static"]]  # fmt: skip
        lines.append("| " + " | ".join(c.replace("|", "\\|") if c.count("\\|") == 0 else c
                                       for c in cells) + " |")  # fmt: skip
    lines += [
        "",
        "Per-axis run parameters (sweep axes and `--set` keys; the stem sets all three): "
        + ", ".join(
            f"`{stem}` -> {', '.join(f'`{m}`' for m in members)}"
            for stem, members in names.AXIS_GROUPS.items()
        )  # fmt: skip
        + ".",
        "",
    ]
    return "\n".join(lines)


def default_path() -> Path:
    return Path(__file__).resolve().parents[1] / "docs" / "config.md"


def write(path: str | Path | None = None) -> Path:
    path = Path(path) if path is not None else default_path()
    path.write_text(render())
    return path


if __name__ == "__main__":
    print(write())
