"""Figures of a tune file (``hafc plot OUT.tune.h5``): the objective and each constraint per
iteration for every start, and the paths over the objective map (two parameters)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ._common import symbol


def _coord_label(name: str, coord: str) -> str:
    return symbol(name)


def _shown(values, coord: str):
    """A search coordinate as the parameter it stands for: exp(ln p) on a log axis."""
    return np.exp(values) if coord == "log" else np.asarray(values)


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
    ax.set_ylabel("objective J, (rad/s)$^2$ s")
    ax.legend(fontsize=7)
    from ..tuning.spec import CONSTRAINTS

    for c, (name, lim) in enumerate(zip(cons, limits, strict=True)):
        q = CONSTRAINTS[name][0]
        a = fig.add_subplot(gs[1 + c, 0], sharex=ax)
        v = it["quantities"][:, :, qs.index(q)]
        for k in range(N):
            a.plot(np.arange(T), v[:, k], marker=".")
        a.axhline(lim, color="k", ls="--", lw=1, label=f"{name} = {lim:g} (the spec's)")
        used = (data.get("verify") or {}).get("limits", {}).get(name, lim)
        if used != lim:  # verify raised it: the answer is under this one
            a.axhline(used, color="C3", ls=":", lw=1.5,
                      label=f"in use after verification: {used:.4g}")  # fmt: skip
        a.set_ylabel(q)
        a.legend(fontsize=7)
    fig.axes[-1].set_xlabel("iteration")
    if ncol == 2:
        m = fig.add_subplot(gs[:, 1])
        sx = lambda v: _shown(v, coords[0])  # noqa: E731
        sy = lambda v: _shown(v, coords[1])  # noqa: E731
        if has_map:
            mp = data["map"]
            Z = np.log10(np.maximum(mp["objective"], 1e-300))
            mx, my = sx(mp["x"]), sy(mp["y"])
            cs = m.contourf(mx, my, Z.T, levels=24, cmap="viridis")
            fig.colorbar(cs, ax=m, label="log10 J, J in (rad/s)$^2$ s")
            infeasible = 1 - np.asarray(mp["feasible"], float)
            if infeasible.any():
                m.contourf(mx, my, infeasible.T, levels=[0.5, 1.5], colors="none",
                           hatches=["//"])  # fmt: skip
                m.contour(mx, my, infeasible.T, levels=[0.5], colors="w", linewidths=1)
        x = it["x"]
        for k in range(N):
            m.plot(sx(x[:, k, 0]), sy(x[:, k, 1]), "-o", ms=3, color="w" if has_map else None,
                   lw=1)  # fmt: skip
            m.plot(sx(x[0, k, 0]), sy(x[0, k, 1]), "s", color="orange")
        if best:
            bx = x[best["iteration"], best["start"]]
            m.plot(sx(bx[0]), sy(bx[1]), "r*", ms=14)
        if coords[0] == "log":
            m.set_xscale("log")
        if coords[1] == "log":
            m.set_yscale("log")
        m.set_xlabel(_coord_label(names[0], coords[0]))
        m.set_ylabel(_coord_label(names[1], coords[1]))
        m.set_title("paths over the objective map (hatched: infeasible)" if has_map else "paths")
    if title:
        fig.suptitle(title)
    return fig
