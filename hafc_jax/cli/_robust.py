"""The robust summary of a sweep with scenarios (``hafc sweep``, ``hafc inspect``): which
scenarios were excluded, and the design point with the lowest worst-case ISE that holds in every
scenario (sweep/robust.py's reductions)."""

from __future__ import annotations

import numpy as np

AXES = ("p", "q", "r")


def robust_lines(res, layout, weights=(0.0, 1.0, 0.0)) -> list[str]:
    """Lines on the scenarios of the open results file ``res`` (``layout``: robust.file_layout):
    the set, the excluded ones, and the best design by worst-case ISE weighted over p, q, r."""
    from hafc_jax.sweep import robust

    status = res.metric("status")
    s = layout.n_scenarios
    w = np.asarray(weights, np.float64)
    ise = res.metric("ise") @ w
    what = "pitch ISE" if np.array_equal(w, [0, 1, 0]) else f"ISE weighted {_fmt_w(w)}"
    out = [
        f"scenarios: {s} ("
        + "; ".join(layout.labels[:4])
        + ("; ..." if s > 4 else "")
        + ")"
        + (
            ""
            if np.all(layout.weights == layout.weights[0])
            else f", weights {', '.join(f'{x:g}' for x in layout.weights)}"
        )  # fmt: skip
    ]
    gone = robust.excluded(layout, status)
    if gone.any():
        names = "; ".join(layout.labels[i] for i in np.flatnonzero(gone))
        out.append(f"excluded from the reductions (the condition does not trim): {names}")
    red = {k: v.reshape(-1) for k, v in robust.reduce(layout, ise, status, "ise").items()}
    holds = red["holds"] == 1
    out.append(
        f"{int(holds.sum())} of {holds.size} design points hold in every scenario (status ok)"
    )
    never = robust.lost(layout, status)
    over = "every scenario"
    if not holds.any() and never.any():
        names = "; ".join(layout.labels[i] for i in np.flatnonzero(never))
        out.append(f"no design point survives {int(never.sum())} scenario(s): {names}")
        red = robust.reduce(layout, ise, status, "ise", skip=never)
        red = {k: v.reshape(-1) for k, v in red.items()}
        holds = red["holds"] == 1
        over = f"the other {int((~never & ~gone).sum())} scenarios"
        out.append(f"{int(holds.sum())} of {holds.size} design points hold in {over}")
    if not holds.any():
        return out
    d = int(np.flatnonzero(holds)[np.argmin(red["worst"][holds])])
    combo = d * s
    design = [a for a in res.axis_names if a not in _scenario_axes(res)]
    where = ", ".join(f"{a}={float(res.param(a)[combo]):g}" for a in design)
    out.append(
        f"robust best (lowest worst-case {what}, ok in {over}): {where}: worst "
        f"{red['worst'][d]:.3g} (binding: {layout.labels[int(red['binding'][d])]}), mean "
        f"{red['mean'][d]:.3g}, q{100 * layout.quantile:g} {red['quantile'][d]:.3g}"
    )
    return out


def _scenario_axes(res) -> list[str]:
    return [str(a) for a in res.grid[-1]["axes"]]


def _fmt_w(w) -> str:
    return "[" + ", ".join(f"{x:g}" for x in w) + "]"
