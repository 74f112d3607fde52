"""Figures of a tune file (``hafc plot OUT.tune.h5``): the objective and each constraint per
iteration for every start, and the paths over the objective map (two parameters)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ._common import symbol


def _coord_label(name: str, coord: str) -> str:
    return f"ln {symbol(name)}" if coord == "log" else symbol(name)


def tune_figure(data: dict, title: str = "") -> Figure:
    """``data``: ``io.tune_store.read_tune``'s dict."""
    it = data["iterates"]
    names, coords = data["names"], data["coords"]
    cons, limits, qs = data["constraints"], data["limits"], data["quantities"]
    has_map = "map" in data and len(names) == 2
    ncol = 2 if has_map or len(names) == 2 else 1
    nrow = 1 + len(cons)
    fig = Figure(figsize=(6.0 * ncol, 2.6 * nrow), layout="constrained")
    gs = fig.add_gridspec(nrow, ncol)
    J = it["objective"]  # (T, N)
    T, N = J.shape
    ax = fig.add_subplot(gs[0, 0])
    for k in range(N):
        ax.semilogy(np.arange(T), J[:, k], marker=".", label=f"start {k}")
        bad = it["status"][:, k] != 0
        ax.semilogy(np.arange(T)[bad], J[bad, k], "kx")
    best = data.get("best")
    if best:
        ax.semilogy([best["iteration"]], [best["objective"]], "r*", ms=12, label="best feasible")
    ax.set_ylabel("objective J")
    ax.legend(fontsize=7)
    from ..tuning.spec import CONSTRAINTS

    for c, (name, lim) in enumerate(zip(cons, limits, strict=True)):
        q = CONSTRAINTS[name][0]
        a = fig.add_subplot(gs[1 + c, 0], sharex=ax)
        v = it["quantities"][:, :, qs.index(q)]
        for k in range(N):
            a.plot(np.arange(T), v[:, k], marker=".")
        a.axhline(lim, color="k", ls="--", lw=1, label=f"{name} = {lim:g}")
        a.set_ylabel(q)
        a.legend(fontsize=7)
    fig.axes[-1].set_xlabel("iteration")
    if ncol == 2:
        m = fig.add_subplot(gs[:, 1])
        if has_map:
            mp = data["map"]
            Z = np.log10(np.maximum(mp["objective"], 1e-300))
            cs = m.contourf(mp["x"], mp["y"], Z.T, levels=24, cmap="viridis")
            fig.colorbar(cs, ax=m, label="log10 J")
            infeasible = 1 - np.asarray(mp["feasible"], float)
            if infeasible.any():
                m.contourf(mp["x"], mp["y"], infeasible.T, levels=[0.5, 1.5], colors="none",
                           hatches=["//"])  # fmt: skip
                m.contour(mp["x"], mp["y"], infeasible.T, levels=[0.5], colors="w",
                          linewidths=1)  # fmt: skip
        x = it["x"]
        for k in range(N):
            m.plot(x[:, k, 0], x[:, k, 1], "-o", ms=3, color="w" if has_map else None, lw=1)
            m.plot(x[0, k, 0], x[0, k, 1], "s", color="orange")
        if best:
            bx = x[best["iteration"], best["start"]]
            m.plot(bx[0], bx[1], "r*", ms=14)
        m.set_xlabel(_coord_label(names[0], coords[0]))
        m.set_ylabel(_coord_label(names[1], coords[1]))
        m.set_title("paths over the objective map (hatched: infeasible)" if has_map else "paths")
    if title:
        fig.suptitle(title)
    return fig
