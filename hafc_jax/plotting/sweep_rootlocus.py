"""Root locus of the pitch-axis PI loop (Figs. 8, 9, 12, 15) for a sweep's law, with the
persistent-excitation levels *measured* in one of its simulated combinations.

The locus itself (hafc_jax.analysis.root_locus) and its drawing (root_locus.plot_root_locus)
are the analysis module's; this file only maps a results file onto their arguments: the law
from the stored config (``analysis.excitation.analysis_law``), Kp, Ki of the pitch axis, mu / R
of the combination, and its pitch-axis PE levels formed by ``analysis.excitation.pe_levels`` as
``hafc analyze`` forms them (same ``gamma_mode`` default).
"""

from __future__ import annotations

import json

import numpy as np

from ._common import new_figure, symbol

PITCH = 1
PE_METRICS = ("pe_alpha0", "pe_alpha1", "pe_gamma")


class RootLocusError(ValueError):
    """A root locus that cannot be drawn from this file (one line)."""


def rootlocus_inputs(res, combos, *, gamma_mode: str | None = None):
    """``(law, c, kp, ki, params)`` of the pitch-axis locus: the sweep's law
    (``analysis.excitation.analysis_law``), the combination ``c`` of ``combos`` with the highest
    learning rate (adaptation on), the pitch-axis gains and the other arguments of
    ``analysis.root_locus`` for ``c``. The PE levels go through ``analysis.excitation.pe_levels``
    with ``gamma_mode`` (default: ``hafc analyze``'s), so the locus is the one whose poles
    ``hafc analyze`` stores for that combination and axis.
    """
    from hafc_jax.analysis import LEARNING_RATE
    from hafc_jax.analysis.excitation import DEFAULT_GAMMA_MODE, config_law, pe_levels

    config = json.loads(res.attr("config_json"))
    try:
        law = config_law(config)
    except ValueError as exc:
        raise RootLocusError(str(exc)) from None
    if not isinstance(law, str):
        raise RootLocusError(f"no root-locus figure for the laws {list(law)} (the paper's only)")
    missing = [m for m in PE_METRICS if m not in res.metric_names]
    if missing:
        raise RootLocusError(f"metrics {', '.join(missing)} missing (old closed loop?)")
    rate_axis = LEARNING_RATE[law]
    c = int(combos[np.argmax(res.param(rate_axis)[combos])])
    pe = pe_levels(
        *(res.metric(m)[[c]] for m in PE_METRICS), gamma_mode=gamma_mode or DEFAULT_GAMMA_MODE
    )
    level = {k: float(v[0, PITCH]) for k, v in pe.items()}
    if law == "direct":
        params = {
            "mu": float(res.param("mu")[c]),
            "alpha0": level["alpha0"],
            "gamma_pe": level["gamma_pe"],
        }
    elif law == "indirect":
        params = {"r": float(res.param("r")[c]), "alpha1": level["alpha1"]}
    else:
        params = {
            "r": float(res.param("r")[c]),
            "alpha0": level["alpha0"],
            "alpha1": level["alpha1"],
        }
    bad = [k for k, v in params.items() if not np.isfinite(v)]
    if bad:
        raise RootLocusError(f"combination {c}: {', '.join(bad)} not finite (not run, or failed?)")
    return law, c, float(config["kp"][PITCH]), float(config["ki"][PITCH]), params


def rootlocus_figure(res, combos, *, rates=None, title: str = "", gamma_mode: str | None = None):
    from hafc_jax.analysis import LEARNING_RATE, root_locus

    from .root_locus import plot_root_locus

    law, c, kp, ki, params = rootlocus_inputs(res, combos, gamma_mode=gamma_mode)
    rates = np.logspace(-1, 5, 241) if rates is None else np.asarray(rates, dtype=float)
    locus = root_locus(law, kp, ki, rates, **params)
    fig, axs = new_figure(height=5.0, width=6.5, sharex=False)
    extra = ", ".join(f"{symbol(k)} = {v:.3g}" for k, v in params.items())
    plot_root_locus(
        locus,
        ax=axs[0, 0],
        rate_label=f"learning rate {symbol(LEARNING_RATE[law])}",
        title=f"{title or f'Root locus, pitch axis, {law} law'}\n(PE levels of combination {c}: "
        f"{extra})",
    )
    axs[0, 0].title.set_fontsize(9)
    picked = ", ".join(f"{a} = {float(res.param(a)[c]):g}" for a in res.axis_names)
    fig.hafc_note = (
        f"root locus: combination {c} ({picked}), the highest {LEARNING_RATE[law]} of the "
        f"{len(combos)} selected; choose another with --select"
    )
    return fig
