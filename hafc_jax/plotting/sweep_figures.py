"""Figures drawn from a sweep results file (hafc_jax.io.Results): selection, then one figure.

Selections: ``"gamma=1e3,mu=0"`` chooses the combinations matching every condition; several
alternatives are separated by ``;`` (or given as repeated ``--select`` on the CLI). Values
match to a relative tolerance of 1e-9. Metrics with a component: ``"ise:q"``.
"""

from __future__ import annotations

import dataclasses
import difflib

import numpy as np

from .. import parameters as _names
from ..sweep import robust as _robust
from ._common import label, symbol
from .metrics import HeatmapData, heatmap, metric_curves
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
            hit = np.isclose(res.param(axis), v, rtol=1e-9, atol=1e-300)
            if not (hit & done).any():
                raise FigureError(
                    f"--select: no finished combination has {axis} = {v:g}; "
                    f"{_values_text(axis, res.axes[axis], v)} in {res.path.name}"
                )
            m &= hit
        keep |= m
    combos = np.flatnonzero(keep)
    if len(combos) == 0:
        raise FigureError("no finished combination matches the selection")
    return combos


def _values_text(axis: str, values, asked: float, most: int = 12) -> str:
    """An axis' values as the user would type them (``%g``): all of them up to ``most``, else
    how many, their range and the two nearest the value asked for."""
    vals = np.unique(np.asarray(values, float))
    if len(vals) <= most:
        return f"{axis} = " + ", ".join(f"{x:g}" for x in vals)
    near = np.sort(vals[np.argsort(np.abs(vals - asked))[:2]])
    return (
        f"{axis} takes {len(vals)} values from {vals[0]:g} to {vals[-1]:g}, nearest "
        f"{asked:g}: {', '.join(f'{x:g}' for x in near)}"
    )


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
        title=_title(title, names.get(lab, lab), res, combos, []),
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
        res.time,
        list(zip(labels, w, strict=True)),
        weight_labels=wl,
        title=_title(title, f"selected {weights}-law weights", res, combos, []),
    )


def _analysis_fields(res) -> tuple[dict, dict]:
    """The file's ``analysis/`` group (``hafc analyze``), read once per Results object."""
    cached = getattr(res, "_hafc_analysis", None)
    if cached is None:
        from ..io.analysis_store import read_analysis_with_attrs

        try:
            cached = read_analysis_with_attrs(res.path)
        except Exception:  # no analysis group (or unreadable): no analysis variables
            cached = ({}, {})
        res._hafc_analysis = cached
    return cached


RATE_LABELS = ("p", "q", "r")  # component_labels gives this tuple for per-rate fields
_AXIS_WORDS = {"p": "roll rate p", "q": "pitch rate q", "r": "yaw rate r"}
# The quantities figures name in words (text, units); others keep their dataset name.
READABLE = {
    "ise": ("ISE", "(rad/s)$^2$ s"),
    "hf_fraction": ("high-frequency fraction of the pitch-rate error", ""),
    "max_abs_error": ("peak tracking error", "rad/s"),
    "plant_delay_margin_s": ("predicted delay margin at the plant input", "s"),
    "lr_delay_margin_s": ("predicted delay margin at the learning rate", "s"),
    "plant_phase_margin_deg": ("predicted phase margin at the plant input", "deg"),
    "plant_gain_margin": ("predicted gain margin at the plant input", "absolute"),
    "objective": ("objective J", "(rad/s)$^2$ s"),
}


def readable_label(name: str, comp: str, fallback: str) -> str:
    """'predicted delay margin at the plant input, pitch rate q (s)' for a known quantity,
    else ``fallback`` (its dataset name): what a colour bar or an axis says."""
    if name not in READABLE:
        return fallback
    text, units = READABLE[name]
    where = f", {_AXIS_WORDS.get(comp, comp)}" if comp else ""
    return f"{text}{where}" + (f" ({units})" if units else "")


def _metric_values(res, metric: str) -> tuple[np.ndarray, str]:
    """``(values (n,), label)`` of a metric of the sweep or a variable of its ``analysis/``
    group (``hafc analyze``; e.g. ``plant_delay_margin_s:q``), one component where it has
    several (``ise:q``; analysis variables are per rate axis p, q, r). In a sweep with
    scenarios, ``worst:``, ``mean:``, ``quantile:``, ``binding:`` or ``holds:`` before it is
    that reduction over the scenarios (sweep/robust.py), every scenario of a design point
    given its design's value; scenarios that no design point survives are left out (the label
    counts those kept; ``hafc inspect`` names the others)."""
    head, _, rest = metric.partition(":")
    if head in _robust.REDUCTIONS and rest:
        return _reduced_values(res, head, rest)
    name, _, comp = metric.partition(":")
    if name in res.metric_names:
        vals = res.metric(name)
        if vals.ndim > 1:
            if not comp:
                labels = res.component_labels(name)
                raise FigureError(
                    f"metric '{name}' has components; write {name}:<one of {', '.join(labels)}>"
                )
            i, lab = _component_index(res, name, comp)
            return vals[:, i], readable_label(name, lab, f"{name} ({lab})")
        return vals, readable_label(name, "", name)
    fields, attrs = _analysis_fields(res)
    if name not in fields:
        hint = "" if fields else f"; run `hafc analyze {res.path}` for the analysis variables"
        close = difflib.get_close_matches(metric, _metric_choices(res, fields), n=1)
        did = f" (did you mean '{close[0]}'?)" if close else ""
        raise FigureError(
            f"no metric '{name}' in {res.path.name}, nor an analysis variable{did}"
            f"{hint}; metrics: {', '.join(res.metric_names)}"
            + (f"; analysis: {', '.join(sorted(fields))}" if fields else "")
        )
    vals = np.asarray(fields[name])
    long_name = attrs.get(name, {}).get("long_name", "")
    if vals.ndim == 1:
        return vals, name
    from ..io.analysis_store import component_labels

    labels = component_labels(name, vals)
    if vals.ndim > 2 or labels is None:
        raise FigureError(
            f"analysis variable '{name}' has shape {vals.shape[1:]} per combination; only "
            "per-axis variables (combination, rate or surface) can be drawn"
        )
    what = "rate axis" if labels == RATE_LABELS else "surface"
    if not comp:
        raise FigureError(
            f"analysis variable '{name}' is per {what}; write {name}:<{'|'.join(labels)}>"
        )
    if comp not in labels:
        raise FigureError(f"analysis variable '{name}' has {', '.join(labels)}; got '{comp}'")
    short = long_name.split(";")[0].split(",")[0] if long_name else ""
    formula = any(ch in short for ch in "_^/=")  # a symbol, not words: left out of a label
    lab = f"{name} ({comp})" + (f"\n{short}" if short and len(short) < 60 and not formula else "")
    return vals[:, labels.index(comp)], readable_label(name, comp, lab)


def _reduced_values(res, how: str, metric: str) -> tuple[np.ndarray, str]:
    layout = _robust.file_layout(res)
    if layout is None:
        raise FigureError(
            f"'{how}:' reduces over a sweep's scenarios; {res.path.name} has no [scenarios]"
        )
    vals, lab = _metric_values(res, metric)
    status = res.metric("status")
    lost = _robust.lost(layout, status)  # scenarios no design point survives: named, left out
    red = _robust.reduce(layout, vals, status, metric.partition(":")[0], skip=lost)[how]
    n = layout.n_scenarios - int(lost.sum()) - int(_robust.excluded(layout, status).sum())
    words = {"worst": f"worst of {n} scenarios", "mean": f"weighted mean of {n} scenarios",
             "binding": f"binding scenario (of {n})", "holds": f"holds in all {n} scenarios",
             "quantile": f"q{100 * layout.quantile:g} of {n} scenarios"}  # fmt: skip
    first, *more = lab.splitlines() or [metric]
    label = "\n".join([f"{words[how]}: {first}", *more])
    return _robust.broadcast(layout, red).astype(np.float64), label


def reduced_axes(res, metric: str) -> list[str]:
    """The scenario axes a reduction (``worst:ise:q``) has reduced over, else []."""
    if metric.partition(":")[0] not in _robust.REDUCTIONS or _robust.file_layout(res) is None:
        return []
    return [str(a) for a in res.grid[-1]["axes"]]


def one_per_design(res, combos, metric: str):
    """The combinations a reduction's figure draws: the first of each design point's selected
    scenarios (every scenario of a design point holds the same reduced value)."""
    if not reduced_axes(res, metric):
        return combos
    layout = _robust.file_layout(res)
    if layout is None:
        return combos
    combos = np.asarray(combos)
    _, first = np.unique(combos // layout.n_scenarios, return_index=True)
    return combos[np.sort(first)]


def _metric_choices(res, fields) -> list[str]:
    """Every name a ``--metric`` can take, components written out (``ise:q``, ``hf_fraction``,
    ``plant_delay_margin_s:q``): what a misspelt one is matched against."""
    out = []
    for name in res.metric_names:
        labels = res.component_labels(name)
        out += [f"{name}:{lab}" for lab in labels] if labels else [name]
    for name, vals in fields.items():
        nd = np.ndim(vals)
        out += [f"{name}:{r}" for r in RATE_LABELS] if nd == 2 else [name] if nd == 1 else []
    return out


def is_fraction(metric: str) -> bool:
    """Metrics bounded in [0, 1] (or flags), drawn on a linear scale."""
    name = metric.partition(":")[0]
    if name in ("binding", "holds"):  # a scenario index, a flag (sweep/robust.py)
        return True
    return "fraction" in name or name.endswith("closed_loop_stable") or name == "status"


def value_scale(metric: str, values) -> str:
    """'linear' or 'log' for a metric's values: fractions and flags linear, positive values
    spanning at least two decades log, everything else linear."""
    if is_fraction(metric):
        return "linear"
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size >= 2 and np.all(v > 0) and v.max() / v.min() >= 100:
        return "log"
    return "linear"


def _default_axes(res, combos, n: int) -> list[str]:
    varying = _varying(res, combos)
    if len(varying) < n:
        raise FigureError(f"need {n} varying grid axes, the selection varies {varying}")
    return varying[:n]


def selection_text(res, combos, drawn: list[str]) -> str:
    """The axes the selection holds fixed (those with several values in the file), e.g.
    'μ = 0, η = 0': what a title should name besides the drawn axes."""
    vals = res.values_at(combos)
    fixed = [
        a
        for a in res.axis_names
        if a not in drawn and len(res.axes[a]) > 1 and len(np.unique(vals[a])) == 1
    ]
    return label({a: vals[a][0] for a in fixed}, fixed)


def _title(title: str, what: str, res, combos, drawn: list[str]) -> str:
    if title:
        return title
    sel = selection_text(res, combos, drawn)
    return f"{what.splitlines()[0]}, {res.path.name}" + (f" ({sel})" if sel else "")


def _several(res, combos, drawn: list[str], what: str) -> FigureError:
    vals = res.values_at(combos)
    extra = [a for a in res.axis_names if a not in drawn and len(np.unique(vals[a])) > 1]
    hint = ", ".join(
        f"{a}=<one of {', '.join(f'{v:g}' for v in np.unique(vals[a])[:4])}"
        + (", ...>" if len(np.unique(vals[a])) > 4 else ">")
        for a in extra
    )
    return FigureError(
        f"the selection matches several {what}: {', '.join(extra)} also vary; fix "
        f"{'it' if len(extra) == 1 else 'them'} with --select {hint}"
    )


def metric_figure(res, combos, *, metric: str = "ise:q", x: str = "", title: str = ""):
    combos = one_per_design(res, combos, metric)
    y, ylab = _metric_values(res, metric)
    x = x or _default_axes(res, combos, 1)[0]
    if x not in res.axis_names:
        raise FigureError(f"'{x}' is not a grid axis (axes: {', '.join(res.axis_names)})")
    vals = res.values_at(combos)
    others = [a for a in _varying(res, combos) if a != x]
    groups: dict[tuple, list[int]] = {}
    for j, c in enumerate(combos):
        groups.setdefault(tuple(vals[a][j] for a in others), []).append(c)
    if len(groups) > MAX_LINES:
        raise _several(res, combos, [x], f"curves ({len(groups)}, at most {MAX_LINES} drawn)")
    status = res.metric("status") if "status" in res.metric_names else np.zeros(res.n, int)
    curves, failed = [], []
    xs = None
    for key, cs in groups.items():
        cs = np.asarray(cs)
        order = np.argsort(res.param(x)[cs])
        cs = cs[order]
        xs = res.param(x)[cs]
        curves.append((label(dict(zip(others, key, strict=True)), others) if others else "", y[cs]))
        failed.append(status[cs] > 0)
    if len({len(c[1]) for c in curves}) > 1:
        raise FigureError("curves differ in length; fix the other axes with --select")
    sel = y[combos]
    if not np.isfinite(sel).any():
        raise FigureError(f"every selected value of {metric} is inf or nan: nothing to draw")
    return metric_curves(
        xs,
        curves,
        x_axis=x,
        ylabel=ylab,
        title=_title(
            title, f"{ylab} versus {symbol(x)}", res, combos, [x, *reduced_axes(res, metric)]
        ),
        logy=value_scale(metric, sel) == "log",
        failed=failed,
    )


def heatmap_grid(res, combos, z, x: str, y: str):
    """``(xu, yu, grid, failed)``: ``z`` of the combinations on the (y, x) cells; a cell
    matched by two combinations (another axis varies) is an error, not a silent choice."""
    xv, yv = res.param(x)[combos], res.param(y)[combos]
    xu, yu = np.unique(xv), np.unique(yv)
    status = res.metric("status") if "status" in res.metric_names else np.zeros(res.n, int)
    grid = np.full((len(yu), len(xu)), np.nan)
    failed = np.zeros(grid.shape, bool)
    filled = np.zeros(grid.shape, bool)
    for c, a, b in zip(combos, xv, yv, strict=True):
        i, j = np.searchsorted(yu, b), np.searchsorted(xu, a)
        if filled[i, j]:
            raise _several(res, combos, [x, y], "slices")
        grid[i, j], failed[i, j], filled[i, j] = z[c], status[c] > 0, True
    return xu, yu, grid, failed


def heatmap_figure(
    res,
    combos,
    *,
    metric: str = "ise:q",
    x: str = "",
    y: str = "",
    title: str = "",
    marks=(),
    contour=None,
):
    combos = one_per_design(res, combos, metric)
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
    xu, yu, grid, failed = heatmap_grid(res, combos, z, x, y)
    if not np.isfinite(grid).any():
        kinds = "inf" if np.isinf(grid).all() else "inf or nan"
        raise FigureError(f"every selected value of {metric} is {kinds}: nothing to colour")
    if isinstance(contour, str):  # "[FIELD=]VALUE", from `hafc plot --contour`
        contour = _contour(res, combos, contour, metric, x, y)
    return heatmap(
        HeatmapData(xu, yu, grid, x, y, failed),
        zlabel=zlab,
        title=_title(
            title,
            f"{zlab} over {symbol(x)} x {symbol(y)}",
            res,
            combos,
            [x, y, *reduced_axes(res, metric)],
        ),
        log_color=value_scale(metric, grid) == "log",
        marks=marks,
        contour=contour,
    )


def _contour(res, combos, text: str, metric: str, x: str, y: str):
    """``--contour [FIELD=]VALUE``: the line where FIELD (default: the drawn quantity) equals
    VALUE, as ``heatmap``'s ``(level, label, grid)``."""
    field, _, value = text.rpartition("=")
    try:
        level = float(value)
    except ValueError:
        raise FigureError(f"--contour expects [quantity=]value, got {text!r}") from None
    field = field or metric
    zc, lab = _metric_values(res, field)
    _, _, grid, _ = heatmap_grid(res, combos, zc, x, y)
    finite = grid[np.isfinite(grid)]
    if not finite.size or not finite.min() < level < finite.max():
        span = f"{finite.min():.4g}..{finite.max():.4g}" if finite.size else "no finite value"
        raise FigureError(f"--contour: {field} = {level:g} is not crossed here ({span})")
    return level, f"{lab.splitlines()[0]} = {level:g}", grid


def default_output(
    results, kind: str, *, metric: str = "", x: str = "", y: str = "", select=(), loop: str = ""
) -> str:
    """The figure's own file name beside the results file, e.g.
    ``mu.heatmap_ise-q_gamma_mu.png``: another figure of the same file does not overwrite it."""
    from pathlib import Path

    parts = [kind]
    if kind in ("bode", "nyquist"):
        parts.append(loop)
    if kind in ("metric", "heatmap"):
        parts.append(metric.replace(":", "-"))
    parts += [a for a in (x, y) if a]
    if select:
        sel = ";".join(select) if not isinstance(select, str) else select
        parts.append("".join(ch if ch.isalnum() or ch in ".-" else "-" for ch in sel))
    stem = "_".join(p for p in parts if p)
    return str(Path(results).with_suffix(f".{stem}.png"))


LOOP_PREFIX = {"plant_input": "plant", "learning_rate": "lr"}


def loop_figure(res, combos, kind: str, *, loop: str = "plant_input", component: str = "q",
                title: str = ""):  # fmt: skip
    """Bode or Nyquist plot of one analysis loop (``plant_input``: where a delay acts, or
    ``learning_rate``: the paper's H) of the one selected combination, for rate axis
    ``component``, with the margins ``hafc analyze`` stored marked."""
    from ..export import loop_polynomials
    from .loops import bode, nyquist

    if loop not in LOOP_PREFIX:
        raise FigureError(f"--loop must be one of {', '.join(LOOP_PREFIX)}, got {loop!r}")
    if len(combos) != 1:
        raise _several(res, combos, [], f"combinations ({len(combos)}; a {kind} plot draws one)")
    fields, _ = _analysis_fields(res)
    if not fields:
        raise FigureError(f"{res.path.name} has no analysis; run `hafc analyze {res.path}`")
    if component not in RATE_LABELS:
        raise FigureError(f"--component must be one of p, q, r, got {component!r}")
    c, i = int(combos[0]), RATE_LABELS.index(component)
    keys = ("kp", "ki", "g", "c", "gamma", "mu", "lam", "r", "alpha0", "alpha1", "gamma_pe")
    v = {k: float(fields[k][c, i]) for k in keys}
    if not np.isfinite(v["g"]):
        raise FigureError(f"combination {c} was not analysed")
    from ..io.analysis_store import read_analysis

    law = str(read_analysis(res.path)[1].get("law", "direct"))
    learn = {k: v[k] for k in ("gamma", "mu", "lam", "r", "alpha0", "alpha1", "gamma_pe")}
    num, den = loop_polynomials(v["kp"], v["ki"], g=v["g"], c=v["c"], law=law, **learn)[loop]
    pre = LOOP_PREFIX[loop]
    margins = {k: float(fields[f"{pre}_{k}"][c, i]) for k in (
        "gain_margin", "phase_margin_deg", "delay_margin_s", "gain_crossover_freq",
        "phase_crossover_freq")}  # fmt: skip
    where = ", ".join(f"{a} = {float(res.param(a)[c]):g}" for a in res.axis_names)
    name = "loop at the plant input" if loop == "plant_input" else "learning-rate loop H"
    title = title or f"{name}, {component} axis, {law} law, combination {c} ({where})"
    fig = (bode if kind == "bode" else nyquist)(num, den, margins, title=title)
    fig.hafc_note = f"{kind}: combination {c} ({where}), {component} axis, {loop} loop"
    return fig


@dataclasses.dataclass(frozen=True)
class FigureOptions:
    """What ``figure`` draws, by kind: ``component`` (time, bode, nyquist), ``weights``
    (weights), ``metric``, ``x`` (metric, heatmap), ``y`` (heatmap), ``title`` (every kind),
    ``loop`` (bode, nyquist), ``contour`` (heatmap: ``[FIELD=]VALUE``, a contour line)."""

    component: str = "q"
    weights: str = "direct"
    metric: str = "ise:q"
    x: str = ""
    y: str = ""
    title: str = ""
    loop: str = "plant_input"
    contour: str | None = None


def figure(res, kind: str, *, select_text=None, **options):
    """Dispatch on ``kind`` (time | weights | metric | heatmap | rootlocus | bode | nyquist);
    ``options``: ``FigureOptions``' fields, by name."""
    try:
        o = FigureOptions(**options)
    except TypeError:
        unknown = sorted(set(options) - {f.name for f in dataclasses.fields(FigureOptions)})
        raise FigureError(f"unknown figure option(s): {', '.join(unknown)}") from None
    if o.contour is not None and kind != "heatmap":
        raise FigureError(f"--contour draws on a heatmap (--kind heatmap), not --kind {kind}")
    combos = select(res, parse_select(select_text))
    if kind in ("bode", "nyquist"):
        return loop_figure(res, combos, kind, loop=o.loop, component=o.component, title=o.title)
    if kind == "time":
        return time_figure(res, combos, component=o.component, title=o.title)
    if kind == "weights":
        return weights_figure(res, combos, weights=o.weights, title=o.title)
    if kind == "metric":
        return metric_figure(res, combos, metric=o.metric, x=o.x, title=o.title)
    if kind == "heatmap":
        return heatmap_figure(
            res, combos, metric=o.metric, x=o.x, y=o.y, title=o.title, contour=o.contour
        )
    if kind == "rootlocus":
        from .sweep_rootlocus import RootLocusError, rootlocus_figure

        try:
            fig = rootlocus_figure(res, combos, title=o.title)
        except RootLocusError as exc:
            raise FigureError(str(exc)) from None
        return fig
    raise FigureError(f"unknown figure kind '{kind}'")
