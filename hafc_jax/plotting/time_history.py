"""Time histories of chosen combinations on one axis (the paper's Figs. 4, 6, 10, 13)."""

from __future__ import annotations

import numpy as np

from ._common import new_figure


def time_histories(
    t: np.ndarray,
    series: list[tuple[str, np.ndarray]],
    *,
    reference: np.ndarray | None = None,
    ylabel: str = "pitch rate q (deg/s)",
    title: str = "",
    scale: float = 180.0 / np.pi,
):
    """One line per (label, y (T,)) and the reference model's output (dashed), y in rad/s
    shown times ``scale`` (deg/s by default)."""
    fig, axs = new_figure()
    ax = axs[0, 0]
    if reference is not None:
        ax.plot(t, np.asarray(reference) * scale, "k--", lw=1.2, label="reference model")
    for lab, y in series:
        ax.plot(t, np.asarray(y) * scale, lw=1.0, label=lab)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    if title:
        ax.set_title(title)
    return fig


def run_history(t, omega, omega_ref, surfaces, *, title: str = ""):
    """One run's time history (``hafc simulate --plot``): the roll, pitch and yaw rates with
    their reference-model outputs (dashed), and the three surfaces; deg/s and deg."""
    fig, axs = new_figure(4, 1, height=1.9)
    d = 180.0 / np.pi
    for k, name in enumerate(("roll rate p", "pitch rate q", "yaw rate r")):
        ax = axs[k, 0]
        ax.plot(t, omega[:, k] * d, lw=1.2, label="aircraft")
        ax.plot(t, omega_ref[:, k] * d, "k--", lw=1, label="reference model")
        ax.set_ylabel(f"{name}\n(deg/s)", fontsize=8)
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=7, loc="upper right")
    ax = axs[3, 0]
    for k, name in enumerate(("aileron", "elevator", "rudder")):
        ax.plot(t, surfaces[:, k] * d, lw=1.2, label=name)
    ax.set_ylabel("surfaces\n(deg)", fontsize=8)
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=7, loc="best", ncol=3)
    ax.grid(alpha=0.3)
    if title:
        axs[0, 0].set_title(title, fontsize=9)
    return fig
