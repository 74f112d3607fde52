"""Tuning over a scenario set (issue 19): one design, every scenario.

A tune spec's ``[scenarios]`` table is the sweep's (``scenario_set.py``: a grid or an
explicit list of run parameters, optional weights); every iterate of every start runs every
scenario, starts x scenarios in one batched gradient call. Per start:

- the **objective** is a reduction of the scenarios' objectives ``J_s`` (``[tune] reduce``),
  with ``w`` the normalised weights:

  - ``"mean"``: ``sum_s w_s J_s``;
  - ``"max"``: ``max_s J_s`` (its gradient is the worst scenario's);
  - ``"softmax"``: the log-sum-exp of ``ln J_s`` at ``temperature`` T,
    ``exp(T ln sum_s w_s exp(ln J_s / T))`` -- the weighted power mean of exponent ``1/T``:
    the mean at T = 1, the max as T -> 0, smooth in between (T is in units of ln J: at
    T = 0.1 a scenario 10% worse than another counts e = 2.7 times more);
  - ``"cvar"``: the conditional value at risk at ``cvar_level`` a, the weighted mean of the
    worst ``1 - a`` of the scenarios' weight (Rockafellar-Uryasev; a scenario at the edge counts
    with its part): the mean at a = 0, the max as a -> 1;

- every **constraint holds at every scenario**: each scenario's normalised constraint is its own
  column of the SQP (constraint-major: constraint j of scenario s is column ``j S + s``);
- the **quantities** a start reports are the worst over its scenarios (the smallest margin, the
  largest HF fraction and ISE; ``scenario_set.larger_is_better``), with the reduced objective in
  the objective's place; the per-scenario values are kept beside them;
- a start's **status** is its worst scenario's (not ok where any scenario left its bounds).

A scenario whose condition does not trim is named in one line and left out before the search
(``prepare``); a set with none left is an error. NumPy only: the reductions act on the
batched gradient function's values and Jacobians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scenario_set import ScenarioSet, larger_is_better

REDUCTIONS = ("mean", "max", "softmax", "cvar")


@dataclass(frozen=True)
class Scenarios:
    """The scenarios a tune runs (those that trim): their run parameters, weights and labels."""

    axes: tuple[str, ...]
    values: np.ndarray  # (S, len(axes))
    weights: np.ndarray  # (S,), normalised to sum 1
    labels: tuple[str, ...]
    excluded: tuple[str, ...]  # the set's scenarios that do not trim, in words

    @property
    def size(self) -> int:
        return len(self.labels)

    def overrides(self, n_points: int) -> dict[str, np.ndarray]:
        """Run-parameter overrides for ``n_points x S`` rows, point-major (a point's scenarios
        are neighbours)."""
        return {a: np.tile(self.values[:, i], n_points) for i, a in enumerate(self.axes)}

    def row(self, s: int) -> dict[str, float]:
        return {a: float(self.values[s, i]) for i, a in enumerate(self.axes)}


def prepare(scenario_set: ScenarioSet | None, trimmed) -> Scenarios | None:
    """The Scenarios to run from the spec's set; ``trimmed(overrides) -> (S,) bool`` says which
    conditions trim. None where the spec has no set. Raises ValueError when none trims."""
    if scenario_set is None:
        return None
    values = np.array(scenario_set.values, np.float64).T.reshape(scenario_set.size, -1)
    labels = tuple(scenario_set.label(s) for s in range(scenario_set.size))
    ok = np.asarray(trimmed({a: values[:, i] for i, a in enumerate(scenario_set.axes)}), bool)
    if not ok.any():
        raise ValueError(f"no scenario of the set trims ({'; '.join(labels)})")
    w = np.asarray(scenario_set.weights, np.float64)[ok]
    if not w.sum() > 0:
        raise ValueError("every scenario that trims has weight 0")
    return Scenarios(
        axes=scenario_set.axes, values=values[ok], weights=w / w.sum(),
        labels=tuple(lb for lb, k in zip(labels, ok, strict=True) if k),
        excluded=tuple(lb for lb, k in zip(labels, ok, strict=True) if not k),
    )  # fmt: skip


def reduction_weights(J, weights, how: str, temperature: float = 0.1, level: float = 0.9):
    """The reduced objective ``R (N,)`` of ``J (N, S)`` (module docstring) and its derivative
    with respect to each ``J_s``, ``dR/dJ (N, S)`` (the weights a gradient is reduced with)."""
    J = np.asarray(J, np.float64)
    w = np.broadcast_to(np.asarray(weights, np.float64), J.shape)
    if how == "mean":
        return np.sum(w * J, -1), w.copy()
    if how == "max" or (how == "cvar" and level >= 1.0):
        k = np.argmax(J, -1)
        d = np.zeros_like(J)
        d[np.arange(len(J)), k] = 1.0
        return J[np.arange(len(J)), k], d
    if how == "softmax":
        with np.errstate(divide="ignore"):
            a = np.log(w) + np.log(np.maximum(J, 1e-300)) / temperature
        top = np.max(a, -1, keepdims=True)
        e = np.exp(a - top)
        lse = top[:, 0] + np.log(np.sum(e, -1))
        R = np.exp(temperature * lse)
        share = e / np.sum(e, -1, keepdims=True)  # d ln R / d ln J_s
        return R, share * R[:, None] / np.maximum(J, 1e-300)
    if how == "cvar":
        tail = 1.0 - level
        order = np.argsort(-J, -1, kind="stable")
        ws = np.take_along_axis(w, order, -1)
        before = np.cumsum(ws, -1) - ws
        part = np.clip(np.minimum(ws, tail - before), 0.0, None) / tail
        d = np.zeros_like(J)
        np.put_along_axis(d, order, part, -1)
        return np.sum(d * J, -1), d
    raise ValueError(f"reduce must be one of {REDUCTIONS}, got {how!r}")


def worst_scenarios(names: tuple[str, ...], values) -> np.ndarray:
    """``(N, k)`` scenario indices from ``(N, S, k)``: per quantity the worst scenario (the
    least of a quantity where larger is better, else the greatest)."""
    v = np.asarray(values)
    cols = [v[:, :, i].argmin(-1) if larger_is_better(q) else v[:, :, i].argmax(-1)
            for i, q in enumerate(names)]  # fmt: skip
    return np.stack(cols, -1)


def worst_quantities(names: tuple[str, ...], values) -> np.ndarray:
    """``(N, k)`` from ``(N, S, k)``: per quantity the worst over the scenarios."""
    v = np.asarray(values)
    return np.take_along_axis(v, worst_scenarios(names, v)[:, None, :], 1)[:, 0, :]


def constraint_columns(g, dg=None):
    """Per-scenario constraints ``g (N, S, c)`` (and ``dg (N, S, c, n)``) as the SQP's columns,
    constraint-major: ``(N, c S)``."""
    n, s, c = g.shape
    cols = np.transpose(g, (0, 2, 1)).reshape(n, c * s)
    if dg is None:
        return cols
    return cols, np.transpose(dg, (0, 2, 1, 3)).reshape(n, c * s, dg.shape[-1])
