"""What the paper does not draw: metric-versus-learning-rate curves and 2-D heatmaps."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._common import new_figure, set_value_scale, symbol


def metric_curves(
    x: np.ndarray,
    curves: list[tuple[str, np.ndarray]],
    *,
    x_axis: str,
    ylabel: str,
    title: str = "",
    logy: bool = False,
    failed: list[np.ndarray] | None = None,
):
    """One line per (label, y (len(x),)) over the values ``x`` of grid axis ``x_axis``.

    ``failed`` (one boolean mask per curve): runs that diverged or went non-finite, whose
    metric covers only the time before the failure; drawn as red crosses, off the line.
    """
    fig, axs = new_figure()
    ax = axs[0, 0]
    any_failed = False
    for k, (lab, y) in enumerate(curves):
        y = np.asarray(y, dtype=float)
        bad = np.zeros(len(y), bool) if failed is None else np.asarray(failed[k], bool)
        line = ax.plot(x, np.where(bad, np.nan, y), "o-", lw=1.2, ms=4, label=lab)[0]
        if bad.any():
            any_failed = True
            ax.plot(np.asarray(x)[bad], y[bad], "x", color=line.get_color(), ms=8, mew=2)
    if any_failed:
        ax.plot([], [], "kx", ms=8, mew=2, label="failed run (metric up to its failure)")
    set_value_scale(ax, x, "x")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(symbol(x_axis))
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    if len(curves) > 1 or (curves and curves[0][0]) or any_failed:
        ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return fig


HEATMAP_FRAME = (0.11, 0.2, 0.66, 0.72)  # left, bottom, width, height (figure fraction)
HEATMAP_COLORBAR = (0.79, 0.2, 0.025, 0.72)


def tick_labels(values) -> list[str]:
    """One style an axis: where the labelled nonzero values are all powers of ten (a decade
    axis), every one as 10^k (not '100, 1000, 10^4'); else each as ``fmt`` writes it."""
    v = np.asarray(values, float)
    nz = v[v != 0]
    with np.errstate(divide="ignore"):
        e = np.log10(np.abs(nz))
    if len(nz) >= 2 and np.all(np.abs(e - np.round(e)) < 1e-9):
        return ["0" if x == 0 else f"$10^{{{round(np.log10(abs(x)))}}}$" for x in v]
    from ._common import fmt

    return [fmt(x) for x in v]


def _ticks(values, limit: int = 12):
    """Indices to label: every value when few; else 0 and the exact decades where there are
    at least three, else every k-th value."""
    v = np.asarray(values, float)
    if len(v) <= limit:
        return list(range(len(v)))
    with np.errstate(divide="ignore"):
        e = np.log10(np.abs(v))
    decades = []
    for i in range(len(v)):  # 0 and exact decades, none next to the previous label
        if (v[i] == 0 or abs(e[i] - round(e[i])) < 1e-9) and (not decades or i - decades[-1] > 1):
            decades.append(i)
    if 3 <= len(decades) <= limit:
        return decades
    step = -(-len(v) // limit)
    return list(range(0, len(v), step))


class HeatmapData(NamedTuple):
    """What ``heatmap`` colours: ``z`` (len(y), len(x)) over the grid axes named ``x_axis``
    and ``y_axis`` (values ``x``, ``y``); ``failed`` (same shape as z, bool): cells of runs
    that diverged or went non-finite."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    x_axis: str
    y_axis: str
    failed: np.ndarray | None = None


def heatmap(
    data: HeatmapData,
    *,
    zlabel: str,
    title: str = "",
    log_color: bool = False,
    marks=(),
    contour=None,
    diverging: bool = False,
):
    """``data.z`` (len(y), len(x)) over two grid axes, cells labelled by value index
    (categorical axes, so decades and zeros sit side by side; at most ~12 tick labels an axis).
    ``data.failed``: cells of runs that diverged or went non-finite, marked with a cross. Cells
    whose value is inf or nan are grey and say so in the legend. ``marks``: ``(x value,
    y value, label)`` tuples drawn as stars (e.g. the best combination). ``contour``: ``(level,
    label)`` draws z's contour at level, ``(level, label, zc)`` that of another grid ``zc`` (same
    shape: e.g. a margin's line over an ISE map). ``diverging``: a
    difference, drawn red/blue centred on zero (``RdBu_r``, symmetric limits)."""
    from matplotlib.colors import CenteredNorm, LogNorm
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    x, y, z, x_axis, y_axis, failed = data
    fig, axs = new_figure(height=4.5, sharex=False)
    ax = axs[0, 0]
    z = np.asarray(z, dtype=float)
    ok = np.isfinite(z) & (z > 0) if log_color else np.isfinite(z)
    finite = z[ok]
    norm = LogNorm(finite.min(), finite.max()) if log_color and finite.size else None
    cmap = matplotlib_cmap("RdBu_r" if diverging else "viridis").with_extremes(bad="0.8")
    if diverging:
        half = float(np.max(np.abs(finite))) if finite.size else 1.0
        norm = CenteredNorm(vcenter=0.0, halfrange=half or 1.0)
    im = ax.imshow(np.where(ok, z, np.nan), origin="lower", aspect="auto", norm=norm, cmap=cmap)
    xi, yi = _ticks(x), _ticks(y)
    ax.set_xticks(xi, tick_labels(x[xi]), rotation=45)
    ax.set_yticks(yi, tick_labels(y[yi]))
    ax.set_xlabel(symbol(x_axis))
    ax.set_ylabel(symbol(y_axis))
    # a fixed frame (no layout engine): every heatmap of this size puts its cells, and so a
    # marked combination, at the same place whatever its colour-bar label (the main job's maps
    # are compared by flipping between them)
    fig.set_layout_engine("none")
    ax.set_position(HEATMAP_FRAME)
    cax = fig.add_axes(HEATMAP_COLORBAR)
    fig.colorbar(im, cax=cax, label=zlabel)
    handles = []
    if (~np.isfinite(z)).any():
        kinds = sorted({"inf" if np.isinf(v) else "nan" for v in z[~np.isfinite(z)]})
        handles.append(Patch(color="0.8", label=" / ".join(kinds) + " (no value)"))
    if failed is not None and np.any(failed):
        rows, cols = np.nonzero(failed)
        ms = 10 if z.size <= 100 else 4
        handles += ax.plot(cols, rows, "rx", ms=ms, mew=1.5, ls="none", label="failed run")
    zc = np.asarray(contour[2], float) if contour is not None and len(contour) > 2 else z
    if contour is not None and np.nanmin(zc) < contour[0] < np.nanmax(zc):
        cs = ax.contour(np.where(np.isfinite(zc), zc, np.nan), levels=[contour[0]], colors="w")
        handles.append(Line2D([], [], color="w", label=contour[1]))
        del cs
    for xv, yv, lab in marks:
        j, i = int(np.argmin(np.abs(x - xv))), int(np.argmin(np.abs(y - yv)))
        handles += ax.plot(j, i, "*", color="red", mec="white", ms=16, ls="none", label=lab)
    if handles:
        leg = ax.legend(handles=handles, fontsize=8, loc="upper left", facecolor="0.5")
        leg.get_frame().set_alpha(0.6)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def matplotlib_cmap(name: str):
    import matplotlib

    return matplotlib.colormaps[name].copy()
