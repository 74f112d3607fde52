"""The sweep option ``[output] gradients = ["gamma", "mu"]``: the objective J and dJ/dln(p).

With it, every chunk also goes through the tuner's cached, jitted gradient function
(``hafc_jax.tuning.gradient``; forward mode for up to four parameters) and the results file gets,
per combination and beside the metrics (they are written by the same chunk write, under the same
``done`` mask, so a killed sweep resumes them like the metrics; docs/hdf5.md):

- ``objective``: J of ``hafc_jax.tuning.Objective`` -- by default the tuning objective's default,
  the pitch-rate ISE plus the divergence terms (``ise_weights = [0, 1, 0]``, barrier weight 1,
  divergence penalty 1); ``[output] objective = {...}`` takes the keys of ``[tune.objective]``;
- ``dobjective_dln_<p>`` for each named parameter: dJ/d ln(p) (same units as J). A per-axis
  group (``kp``, ``ki``, ``ref_a``) is the derivative along a common scaling of its three
  members, the sum of their dJ/d ln(p_i).

The metrics and histories are those of the plain forward batch (unchanged by the option); J and
its gradient come from the gradient function's run of the same parameters (equal to
``simulate``'s objective to rounding, tests/test_sweep_gradients.py).

Validation: ``check_gradient_names`` at spec parsing (no JAX: an unknown name, a trim or integer
parameter, a repeated name, an unknown objective key: one line naming it), and
``check_gradient_values`` once the base config is resolved (every value the grid or the base
config gives a named parameter must be > 0, or ln(p) is undefined).
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import parameters as pnames
from .errors import SpecError

PREFIX = "dobjective_dln_"
OBJECTIVE_NAME = "objective"
# tuning.Objective's keyword arguments (checked against the dataclass in the tests; kept here
# so a spec is validated without importing JAX)
OBJECTIVE_KEYS = (
    "ise_weights",
    "effort_weight",
    "hf_weight",
    "barrier_weight",
    "divergence_penalty",
)
_TRIM = pnames.CONDITION_FIELDS[:2]  # eas_kt, altitude_ft (damage_case is an integer)


def dataset_name(name: str) -> str:
    return PREFIX + name


def members(name: str) -> tuple[str, ...]:
    """The RunParams fields a gradient name stands for (a group: its three axes)."""
    return pnames.AXIS_GROUPS.get(name, (name,))


def check_gradient_names(names, objective: dict[str, Any]) -> None:
    """One-line SpecError for a name that cannot be a gradient of ``[output] gradients``."""
    known = pnames.FLOAT_FIELDS + tuple(pnames.AXIS_GROUPS)
    seen = set()
    for n in names:
        if n in pnames.INT_FIELDS:
            raise SpecError(f"output.gradients: {n} is an integer run parameter; no dJ/dln({n})")
        if n in _TRIM:
            raise SpecError(
                f"output.gradients: {n} sets the trim, which a sweep solves on the host; no "
                f"dJ/dln({n}) here (jax.grad of closed_loop.simulate differentiates it: "
                "docs/design.md)"
            )
        if n not in known:
            close = difflib.get_close_matches(n, known, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise SpecError(f"output.gradients: unknown run parameter '{n}'{hint}")
        if n in seen:
            raise SpecError(f"output.gradients: '{n}' is named twice")
        seen.add(n)
    if objective and not names:
        raise SpecError("output.objective is used only with output.gradients")
    for k, v in objective.items():
        if k not in OBJECTIVE_KEYS:
            close = difflib.get_close_matches(k, OBJECTIVE_KEYS, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise SpecError(f"output.objective: unknown key '{k}'{hint}")
        if k == "ise_weights":
            ok = isinstance(v, list | tuple) and len(v) == 3
            ok = ok and all(isinstance(w, int | float) and not isinstance(w, bool) for w in v)
            if not ok:
                raise SpecError("output.objective.ise_weights must be three numbers [p, q, r]")
        elif isinstance(v, bool) or not isinstance(v, int | float):
            raise SpecError(f"output.objective.{k} must be a number, got {v!r}")


def check_gradient_values(spec, grid, base_params) -> None:
    """Every value a named parameter takes (its grid axis, else the base config) must be > 0
    and finite: the derivative is with respect to ln(p)."""
    for n in spec.output.gradients:
        group = members(n)
        base = {f: np.asarray(getattr(base_params, f), np.float64).reshape(-1) for f in group}
        same = all(np.array_equal(base[group[0]], base[f]) for f in group)
        for f in group:
            src = f if f in grid.values else pnames.GROUP_OF.get(f)  # axis gamma sets gamma_q
            if src in grid.values:
                v, where, shown = np.asarray(grid.values[src], np.float64), f"grid.{src}", src
            else:
                v, where = base[f], "the base config (not swept)"
                shown = n if same else f
            bad = v[~(np.isfinite(v) & (v > 0))]
            if bad.size:
                raise SpecError(
                    f"output.gradients: {shown} = {bad[0]:g} in {where}; dJ/dln({n}) needs "
                    f"{shown} > 0 at every combination"
                )


def objective_of(spec):
    """The ``tuning.Objective`` of the spec's ``[output] objective`` table."""
    from ..tuning.objective import Objective

    o = dict(spec.output.objective)
    if "ise_weights" in o:
        o["ise_weights"] = tuple(float(w) for w in o["ise_weights"])
    return Objective(**{k: (v if k == "ise_weights" else float(v)) for k, v in o.items()})


def attrs_of(spec) -> dict[str, str]:
    """Root attributes of a file with gradients (docs/hdf5.md)."""
    import dataclasses

    return {
        "gradients": json.dumps(list(spec.output.gradients)),
        "objective_json": json.dumps(dataclasses.asdict(objective_of(spec))),
    }


@dataclass(frozen=True)
class WithGradients:
    """``simulate_batch`` plus J and dJ/dln(p) as extra metrics (picklable: the cluster's
    workers get it by reference, like the plain function)."""

    simulate_batch: Callable
    names: tuple[str, ...]
    objective: Any  # tuning.Objective (frozen, hashable)

    def __call__(self, config, params):
        import jax.numpy as jnp

        from ..closed_loop import inputs, structure
        from ..tuning.gradient import gradient_function

        traj = self.simulate_batch(config, params)
        fields = tuple(dict.fromkeys(f for n in self.names for f in members(n)))
        fn = gradient_function(
            structure(config), fields, ("log",) * len(fields), ("objective",),
            self.objective, "auto", True,
        )  # fmt: skip
        tables, vectors, cn = inputs(config, params)
        x = jnp.stack([jnp.log(jnp.asarray(getattr(params, f), jnp.float64)) for f in fields], -1)
        vals, jac, _ = fn(x, params, tables, vectors, cn)
        out = dict(traj.metrics._asdict())
        out[OBJECTIVE_NAME] = vals[:, 0]
        for n in self.names:
            cols = [fields.index(f) for f in members(n)]
            out[dataset_name(n)] = sum(jac[:, 0, i] for i in cols)
        return traj._replace(metrics=out)


def with_gradients(spec, simulate_batch: Callable) -> Callable:
    """``simulate_batch`` itself without ``[output] gradients``, else the wrapped one."""
    if not spec.output.gradients:
        return simulate_batch
    return WithGradients(simulate_batch, tuple(spec.output.gradients), objective_of(spec))
