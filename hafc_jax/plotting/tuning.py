"""Figures of a tune file (``hafc plot OUT.tune.h5``): the objective and each constraint per
iteration for every start, the paths over the objective map (two parameters), and, for a tune
over a scenario set, the answer at every scenario (its objective and tightest predicted
margin, the binding scenario marked)."""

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
    from ..tuning.spec import feasible_under, limits_in_use, predictor_of

    it = data["iterates"]
    names, cons, limits, qs = data["names"], data["constraints"], data["limits"], data["quantities"]
    has_map = "map" in data and len(names) == 2
    ncol = 2 if has_map or len(names) == 2 else 1
    per_scenario = (data.get("best") or {}).get("scenarios")
    nrow = 1 + len(cons) + (1 if per_scenario else 0)
    fig = Figure(figsize=(6.0 * ncol, 2.6 * nrow + (0.8 if per_scenario else 0.0)),
                 layout="constrained")  # fmt: skip
    gs = fig.add_gridspec(nrow, ncol)
    predictor = predictor_of(qs)
    in_use = limits_in_use(cons, limits, data.get("verify"))
    feasible = feasible_under(it["quantities"], it["status"], qs, in_use, predictor)
    ax = fig.add_subplot(gs[0, 0])
    _objective_panel(ax, it, feasible, data.get("best"))
    for c, (name, lim) in enumerate(zip(cons, limits, strict=True)):
        _constraint_panel(fig.add_subplot(gs[1 + c, 0], sharex=ax), it, name, lim, data)
    fig.axes[-1].set_xlabel("iteration")
    if ncol == 2:
        _paths_panel(fig, fig.add_subplot(gs[: 1 + len(cons), 1]), data, feasible, has_map)
    if per_scenario:
        _scenario_panel(fig.add_subplot(gs[-1, :]), per_scenario, cons, limits, data)
    if title:
        fig.suptitle(title)
    return fig


def _objective_panel(ax, it: dict, feasible, best: dict | None) -> None:
    """J per iteration for every start: diverged iterates crossed, infeasible ones ringed (under
    the limits in use), the answer starred."""
    J = it["objective"]  # (T, N)
    T, N = J.shape
    for k in range(N):
        ax.semilogy(np.arange(T), J[:, k], marker=".", label=f"start {k}")
        bad = it["status"][:, k] != 0
        ax.semilogy(np.arange(T)[bad], J[bad, k], "kx")
    its = np.broadcast_to(np.arange(T)[:, None], J.shape)
    if (~feasible).any():  # under the limits in use: the star is the best of the others
        ax.semilogy(its[~feasible], J[~feasible], "o", mfc="none", mec="0.45", ms=7,
                    label="infeasible (limits in use)")  # fmt: skip
    if best:
        ax.semilogy([best["iteration"]], [best["objective"]], "r*", ms=12, label="best feasible")
    ax.set_ylabel("objective J, (rad/s)$^2$ s")
    ax.legend(fontsize=7)


def _constraint_panel(a, it: dict, name: str, lim: float, data: dict) -> None:
    """One constrained quantity per iteration for every start, with the spec's limit and the
    one in use after verification where it moved."""
    from ..tuning.spec import constraint_quantity, predictor_of

    qs = data["quantities"]
    q = constraint_quantity(name, predictor_of(qs))[0]
    v = it["quantities"][:, :, qs.index(q)]
    T, N = v.shape
    for k in range(N):
        a.plot(np.arange(T), v[:, k], marker=".")
    a.axhline(lim, color="k", ls="--", lw=1, label=f"{name} = {lim:g} (the spec's)")
    used = (data.get("verify") or {}).get("limits", {}).get(name, lim)
    if used != lim:  # verify raised it: the answer is under this one
        a.axhline(used, color="C3", ls=":", lw=1.5,
                  label=f"in use after verification: {used:.4g}")  # fmt: skip
    a.set_ylabel(q)
    a.legend(fontsize=7)


def _paths_panel(fig, m, data: dict, feasible, has_map: bool) -> None:
    """Two parameters: every start's path (dots feasible, rings infeasible, squares the starts,
    the star the answer), over the objective map and its infeasible region where the file has
    one."""
    it, names, coords, best = data["iterates"], data["names"], data["coords"], data.get("best")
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
    for k in range(x.shape[1]):
        line = m.plot(sx(x[:, k, 0]), sy(x[:, k, 1]), "-", color="w" if has_map else None,
                      lw=1)[0]  # fmt: skip
        f = feasible[:, k]
        m.plot(sx(x[f, k, 0]), sy(x[f, k, 1]), "o", ms=4, color=line.get_color())
        m.plot(sx(x[~f, k, 0]), sy(x[~f, k, 1]), "o", ms=5, mfc="none",
               mec=line.get_color())  # fmt: skip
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
    m.set_title("paths over the objective map (hatched: infeasible)" if has_map
                else "paths (dots: feasible, rings: infeasible)\n[tune] map = n draws the "
                "objective map and its feasible edge", fontsize=9)  # fmt: skip


def _scenario_panel(ax, rows: list[dict], cons, limits, data: dict) -> None:
    """The answer at every scenario: its objective (bars, log) and its tightest predicted
    margin relative to its limit (markers, right axis; below 1: violated)."""
    from ..tuning.spec import constraint_quantity, predictor_of

    predictor = predictor_of(data["quantities"])
    x = np.arange(len(rows))
    J = np.array([r["objective"] for r in rows])
    worst = int(np.argmax(J))
    ax.bar(x, J, color=["C3" if k == worst else "C0" for k in x])
    ax.set_yscale("log")
    ax.set_ylabel("J at the scenario")
    ax.set_xticks(x, [r["scenario"].replace(", ", "\n") for r in rows], fontsize=7)
    used = (data.get("verify") or {}).get("limits", {})
    mins = [(constraint_quantity(c, predictor)[0], used.get(c, lim))
            for c, lim in zip(cons, limits, strict=True)
            if constraint_quantity(c, predictor)[1] == "min"]  # fmt: skip
    if mins:
        tw = ax.twinx()
        ratio = [min(r[q] / lim for q, lim in mins) for r in rows]
        tw.plot(x, ratio, "ko", ms=5, label="tightest margin / its limit")
        tw.axhline(1.0, color="k", ls="--", lw=1)
        tw.set_ylabel("margin / limit")
        tw.legend(fontsize=7, loc="upper left")
    ax.set_title(f"the answer at every scenario (red: the worst J, {rows[worst]['scenario']})")
