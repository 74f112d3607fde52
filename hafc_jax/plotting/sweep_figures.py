"""Figures drawn from a sweep results file (hafc_jax.io.Results): selection, then one figure.

Selections: ``"gamma=1e3,mu=0"`` chooses the combinations matching every condition; several
alternatives are separated by ``;`` (or given as repeated ``--select`` on the CLI). Values
match to a relative tolerance of 1e-9. Metrics with a component: ``"ise:q"``.
"""

from __future__ import annotations

import numpy as np

from .. import parameters as _names
from ._common import label
from .metrics import heatmap, metric_curves
from .time_history import time_histories
from .weights import weight_histories

MAX_LINES = 10


class FigureError(ValueError):
    """A figure that cannot be drawn from this file as asked (one line)."""


def parse_select(texts: list[str] | str | None) -> list[dict[str, float]]:
    if not texts:
        return []
    if isinstance(texts, str):
        texts = [texts]
    alternatives = []
    for text in texts:
        for alt in text.split(";"):
            alt = alt.strip()
            if not alt:
                continue
            cond = {}
            for part in alt.split(","):
                key, sep, val = part.partition("=")
                if not sep:
                    raise FigureError(f"--select expects axis=value[,axis=value], got {part!r}")
                try:
                    cond[key.strip()] = float(val)
                except ValueError:
                    raise FigureError(f"--select {key.strip()}: {val!r} is not a number") from None
            alternatives.append(cond)
    return alternatives


def select(res, alternatives: list[dict[str, float]]) -> np.ndarray:
    """Done combinations matching any alternative (all, if none given), in file order."""
    done = res.done
    if not alternatives:
        return np.flatnonzero(done)
    keep = np.zeros(res.n, dtype=bool)
    for cond in alternatives:
        m = done.copy()
        for axis, v in cond.items():
            if axis not in res.axis_names:
                raise FigureError(
                    f"--select: '{axis}' is not a grid axis of {res.path.name} "
                    f"(axes: {', '.join(res.axis_names)})"
                )
            m &= np.isclose(res.param(axis), v, rtol=1e-9, atol=1e-300)
        keep |= m
    combos = np.flatnonzero(keep)
    if len(combos) == 0:
        raise FigureError("no finished combination matches the selection")
    return combos


def _varying(res, combos) -> list[str]:
    vals = res.values_at(combos)
    varying = [a for a in res.axis_names if len(np.unique(vals[a])) > 1]
    return varying or [a for a in res.axis_names if len(res.axes[a]) > 1] or res.axis_names[:1]


def _labels(res, combos) -> list[str]:
    axes = _varying(res, combos)
    vals = res.values_at(combos)
    return [label({a: vals[a][i] for a in axes}, axes) for i in range(len(combos))]


_FAILED = {k: v for k, v in _names.STATUS_NAMES.items() if k != 0}
# The file's weight labels (hafc_jax.io.hdf5) as the paper writes them.
_WEIGHT_TEX = {
    "W[q,q]": r"$W_{q,q}$",
    "W[q,delta_e]": r"$W_{q,\delta_e}$",
    "dA1[q,q]": r"$\Delta\hat{A}_1[q,q]$",
    "dB[q,delta_e]": r"$\Delta\hat{B}[q,\delta_e]$",
}


def _mark_failures(res, combos, labels, series, t):
    """A failed run is frozen from its failure on (docs/design.md): end its line there and say
    so in its label, rather than draw the frozen values."""
    if "status" not in res.metric_names:
        return labels, series
    status = res.metric("status")[combos]
    fail_t = (
        res.metric("failure_time_s")[combos]
        if "failure_time_s" in res.metric_names
        else np.full(len(combos), np.inf)
    )
    labels, series = list(labels), [np.array(y, dtype=float) for y in series]
    for i, (st, tf) in enumerate(zip(status, fail_t, strict=True)):
        if int(st) in _FAILED:
            when = f" at {tf:.1f} s" if np.isfinite(tf) else ""
            labels[i] += f" ({_FAILED[int(st)]}{when})"
            if np.isfinite(tf):
                series[i][t > tf] = np.nan
    return labels, series


def _cap(combos, limit=MAX_LINES):
    return combos[:limit]


def _component_index(res, field: str, component: str) -> tuple[int, str]:
    labels = res.component_labels(field)
    if not labels:
        return -1, ""
    if component in labels:
        return labels.index(component), component
    try:
        i = int(component)
    except ValueError:
        raise FigureError(
            f"'{field}' has components {', '.join(labels)}; got '{component}'"
        ) from None
    if not 0 <= i < len(labels):
        raise FigureError(f"component {i} out of range for '{field}' ({len(labels)} components)")
    return i, labels[i]


def time_figure(res, combos, *, component: str = "q", title: str = ""):
    t = res.time
    if t is None:
        raise FigureError(f"{res.path.name} holds no histories (a metrics-only sweep)")
    combos = _cap(combos)
    i, lab = _component_index(res, "omega", component)
    omega = res.history("omega", combos)[..., i]
    ref = None
    if "omega_ref" in res.history_names:
        ref = res.history("omega_ref", combos[:1])[0, :, i]
    names = {"p": "roll rate p", "q": "pitch rate q", "r": "yaw rate r"}
    labels, omega = _mark_failures(res, combos, _labels(res, combos), omega, t)
    return time_histories(
        t,
        list(zip(labels, omega, strict=True)),
        reference=ref,
        ylabel=f"{names.get(lab, lab)} (deg/s)",
        title=title,
    )


def weights_figure(res, combos, *, weights: str = "direct", title: str = ""):
    name = f"weights_{weights}_selected"
    if name not in res.history_names:
        raise FigureError(f"{res.path.name} holds no '{name}' history")
    combos = _cap(combos)
    w = res.history(name, combos)
    wl = [_WEIGHT_TEX.get(w, w) for w in res.component_labels(name)] or None
    labels, w = _mark_failures(res, combos, _labels(res, combos), w, res.time)
    return weight_histories(
        res.time, list(zip(labels, w, strict=True)), weight_labels=wl, title=title
    )


def _metric_values(res, metric: str) -> tuple[np.ndarray, str]:
    name, _, comp = metric.partition(":")
    vals = res.metric(name)
    if vals.ndim > 1:
        if not comp:
            labels = res.component_labels(name)
            raise FigureError(
                f"metric '{name}' has components; write {name}:<one of {', '.join(labels)}>"
            )
        i, lab = _component_index(res, name, comp)
        return vals[:, i], f"{name} ({lab})"
    return vals, name


def _default_axes(res, combos, n: int) -> list[str]:
    varying = _varying(res, combos)
    if len(varying) < n:
        raise FigureError(f"need {n} varying grid axes, the selection varies {varying}")
    return varying[:n]


def metric_figure(res, combos, *, metric: str = "ise:q", x: str = "", title: str = ""):
    y, ylab = _metric_values(res, metric)
    x = x or _default_axes(res, combos, 1)[0]
    if x not in res.axis_names:
        raise FigureError(f"'{x}' is not a grid axis (axes: {', '.join(res.axis_names)})")
    vals = res.values_at(combos)
    others = [a for a in _varying(res, combos) if a != x]
    groups: dict[tuple, list[int]] = {}
    for j, c in enumerate(combos):
        groups.setdefault(tuple(vals[a][j] for a in others), []).append(c)
    status = res.metric("status") if "status" in res.metric_names else np.zeros(res.n, int)
    curves, failed = [], []
    xs = None
    for key, cs in list(groups.items())[:MAX_LINES]:
        cs = np.asarray(cs)
        order = np.argsort(res.param(x)[cs])
        cs = cs[order]
        xs = res.param(x)[cs]
        curves.append((label(dict(zip(others, key, strict=True)), others) if others else "", y[cs]))
        failed.append(status[cs] > 0)
    if len({len(c[1]) for c in curves}) > 1:
        raise FigureError("curves differ in length; fix the other axes with --select")
    positive = np.all(y[combos][np.isfinite(y[combos])] > 0)
    return metric_curves(
        xs, curves, x_axis=x, ylabel=ylab, title=title, logy=bool(positive), failed=failed
    )


def heatmap_figure(
    res, combos, *, metric: str = "ise:q", x: str = "", y: str = "", title: str = ""
):
    z, zlab = _metric_values(res, metric)
    if not x or not y:
        ax_default = _default_axes(res, combos, 2)
        x = x or next(a for a in ax_default if a != y)
        y = y or next(a for a in ax_default if a != x)
    for a in (x, y):
        if a not in res.axis_names:
            raise FigureError(f"'{a}' is not a grid axis (axes: {', '.join(res.axis_names)})")
    if x == y:
        raise FigureError(f"a heatmap needs two different grid axes, got x = y = '{x}'")
    xv, yv = res.param(x)[combos], res.param(y)[combos]
    xu, yu = np.unique(xv), np.unique(yv)
    status = res.metric("status") if "status" in res.metric_names else np.zeros(res.n, int)
    grid = np.full((len(yu), len(xu)), np.nan)
    failed = np.zeros(grid.shape, bool)
    filled = np.zeros(grid.shape, bool)
    for c, a, b in zip(combos, xv, yv, strict=True):
        i, j = np.searchsorted(yu, b), np.searchsorted(xu, a)
        if not filled[i, j]:  # first match wins; fix other axes with --select
            grid[i, j], failed[i, j], filled[i, j] = z[c], status[c] > 0, True
    positive = bool(np.all(grid[np.isfinite(grid)] > 0))
    return heatmap(
        xu,
        yu,
        grid,
        x_axis=x,
        y_axis=y,
        zlabel=zlab,
        title=title,
        log_color=positive,
        failed=failed,
    )


def figure(
    res,
    kind: str,
    *,
    select_text=None,
    component: str = "q",
    weights: str = "direct",
    metric: str = "ise:q",
    x: str = "",
    y: str = "",
    title: str = "",
):
    """Dispatch on ``kind`` (time | weights | metric | heatmap | rootlocus)."""
    combos = select(res, parse_select(select_text))
    if kind == "time":
        return time_figure(res, combos, component=component, title=title)
    if kind == "weights":
        return weights_figure(res, combos, weights=weights, title=title)
    if kind == "metric":
        return metric_figure(res, combos, metric=metric, x=x, title=title)
    if kind == "heatmap":
        return heatmap_figure(res, combos, metric=metric, x=x, y=y, title=title)
    if kind == "rootlocus":
        from .sweep_rootlocus import RootLocusError, rootlocus_figure

        try:
            return rootlocus_figure(res, combos, title=title)
        except RootLocusError as exc:
            raise FigureError(str(exc)) from None
    raise FigureError(f"unknown figure kind '{kind}'")
