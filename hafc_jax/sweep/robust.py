"""Robust reductions over a sweep's scenarios (``[scenarios]``, scenario_set.py; issue 19).

For one quantity (a metric component or an analysis variable, ``(n_combinations,)``) and the
statuses, per design point (the grid without its last dimension, ``scenario``):

- ``worst``: the largest value over the scenarios (the smallest for margins: a quantity whose
  name holds ``margin`` or ``stable`` is better larger); a scenario that diverged (status 1 or
  2) is the worst there is (+inf, -inf for margins);
- ``mean``: the weighted mean (the spec's weights), +inf (-inf) where a scenario diverged;
- ``quantile``: the weighted quantile at the spec's level (of the badness: 1 - level for
  margins): the smallest value whose scenarios' weight, with all better ones, reaches it;
- ``binding``: the scenario (index along ``scenario``) that gives ``worst``; the first of ties;
- ``holds``: 1 where every used scenario's status is 0 (ok), else 0.

A scenario whose condition does not trim (status 3) is excluded from the reductions of every
design point (``excluded`` says which, ``hafc sweep`` names them); its weight is dropped, the
others keep theirs. A design point with a scenario not run yet (status -1) gets NaN (binding
-1). Computed on read from the stored per-scenario values (they stay the truth: a resumed or
re-analysed file's reductions are never stale); NumPy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scenario_set import SCENARIO_DIM, larger_is_better

REDUCTIONS = ("worst", "mean", "quantile", "binding", "holds")
TRIM_FAILED = 3


@dataclass(frozen=True)
class Layout:
    """Where a file's scenarios lie: the grid shape, the design shape and the weights."""

    shape: tuple[int, ...]  # the whole grid (design dims, then scenario)
    weights: np.ndarray  # (S,)
    quantile: float
    labels: tuple[str, ...]  # scenario s in words

    @property
    def design_shape(self) -> tuple[int, ...]:
        return self.shape[:-1]

    @property
    def n_scenarios(self) -> int:
        return self.shape[-1]


def layout_of(grid: list[dict], shape, scenarios) -> Layout | None:
    """The Layout of a file with scenarios (its grid, shape and ``SweepSpec.scenarios``), or
    None where it has none."""
    if scenarios is None or not grid or str(grid[-1]["dim"]) != SCENARIO_DIM:
        return None
    labels = tuple(scenarios.label(s) for s in range(scenarios.size))
    return Layout(tuple(int(n) for n in shape), np.asarray(scenarios.weights, np.float64),
                  scenarios.quantile, labels)  # fmt: skip


def excluded(layout: Layout, status: np.ndarray) -> np.ndarray:
    """Scenarios whose trim failed at any design point (bool ``(S,)``)."""
    st = np.asarray(status).reshape(layout.shape)
    return np.any(st == TRIM_FAILED, axis=tuple(range(st.ndim - 1)))


def lost(layout: Layout, status: np.ndarray) -> np.ndarray:
    """Scenarios that no design point survives (every run not ok; trimmed ones only)."""
    st = np.asarray(status).reshape(-1, layout.n_scenarios)
    return ~np.any(st == 0, axis=0) & ~excluded(layout, status)


def reduce(layout: Layout, values, status, name: str, skip=None) -> dict[str, np.ndarray]:
    """Every reduction of ``values`` ``(n,)`` (module docstring), each over the design shape;
    ``skip`` (bool ``(S,)``) leaves out more scenarios (e.g. ``lost``)."""
    v = np.asarray(values, np.float64).reshape(layout.shape)
    st = np.asarray(status).reshape(layout.shape)
    use = ~excluded(layout, status)  # (S,)
    if skip is not None:
        use &= ~np.asarray(skip, bool)
    better_large = larger_is_better(name)
    worst_value = -np.inf if better_large else np.inf
    bad = np.where(np.isin(st, (1, 2)), worst_value, v)  # a diverged scenario is the worst
    pending = np.any((st < 0)[..., use], axis=-1)
    # badness: larger is worse, so every reduction is one of "max"
    b = -bad if better_large else bad
    b = np.where(use, b, -np.inf)  # excluded scenarios never bind
    with np.errstate(invalid="ignore"):
        binding = np.argmax(np.where(np.isnan(b), -np.inf, b), axis=-1)
    worst_b = np.take_along_axis(b, binding[..., None], -1)[..., 0]
    w = np.where(use, layout.weights, 0.0)
    w = w / w.sum()
    with np.errstate(invalid="ignore"):
        mean_b = np.sum(np.where(w > 0, b, 0.0) * w, axis=-1)
    quant_b = _weighted_quantile(b, w, layout.quantile)
    sign = -1.0 if better_large else 1.0
    out = {
        "worst": sign * worst_b,
        "mean": sign * mean_b,
        "quantile": sign * quant_b,
        "binding": binding.astype(np.int64),
        "holds": np.all((st == 0)[..., use], axis=-1).astype(np.int64),
    }
    if not use.any():
        pending = np.ones(layout.design_shape, bool)
    for k in ("worst", "mean", "quantile"):
        out[k] = np.where(pending, np.nan, out[k])
    out["binding"] = np.where(pending, -1, out["binding"])
    out["holds"] = np.where(pending, 0, out["holds"])
    return out


def _weighted_quantile(b: np.ndarray, w: np.ndarray, level: float) -> np.ndarray:
    """Per design point, the smallest badness whose weight with every smaller one's reaches
    ``level`` (``w`` sums to 1; zero-weight scenarios never chosen)."""
    order = np.argsort(b, axis=-1, kind="stable")
    bs = np.take_along_axis(b, order, -1)
    ws = np.broadcast_to(w, b.shape)
    ws = np.take_along_axis(ws, order, -1)
    cum = np.cumsum(ws, axis=-1)
    k = np.argmax((cum >= level - 1e-12) & (ws > 0), axis=-1)
    return np.take_along_axis(bs, k[..., None], -1)[..., 0]


def broadcast(layout: Layout, reduced: np.ndarray) -> np.ndarray:
    """A design-shaped reduction as a per-combination ``(n,)`` array (every scenario of a
    design point gets its design's value): what the figures' selections index."""
    r = np.asarray(reduced)
    return np.broadcast_to(r[..., None], layout.shape).reshape(-1)


def scenario_index(layout: Layout, combos) -> np.ndarray:
    """The scenario (index along ``scenario``) of each combination."""
    return np.asarray(combos) % layout.n_scenarios


def file_layout(res) -> Layout | None:
    """The Layout of an open results file (``io.Results``), from its stored spec; None where
    the file has no scenarios."""
    from .spec import SweepSpec

    text = res.attr("spec_json")
    if not text:
        return None
    try:
        spec = SweepSpec.model_validate_json(text)
    except ValueError:
        return None
    return layout_of(res.grid, res.shape, spec.scenarios)
