"""Bode and Nyquist plots of the bounded linear analysis' loops with their margins marked."""

from __future__ import annotations

import numpy as np

from ._common import new_figure


def frequency_response(num, den, w):
    """L(jw) of ``num/den`` (coefficients highest power first)."""
    s = 1j * np.asarray(w, float)
    return np.polyval(num, s) / np.polyval(den, s)


def _freqs(margins: dict, n: int = 800):
    ws = [margins.get(k) for k in ("gain_crossover_freq", "phase_crossover_freq")]
    ws = [w for w in ws if w is not None and np.isfinite(w) and w > 0]
    lo = min(ws + [1.0]) / 100.0
    hi = max(ws + [1.0]) * 100.0
    return np.logspace(np.log10(lo), np.log10(hi), n)


def gm_text(gm: float) -> str:
    """The gain margin in dB; below 0 dB it is a gain-reduction margin (a conditionally
    stable loop: the loop is unstable once its gain falls by that much), and says so."""
    if not np.isfinite(gm):
        return "inf"
    db = 20 * np.log10(gm)
    return f"{db:.1f} dB" + (f" (unstable if the gain falls {-db:.1f} dB)" if db < 0 else "")


def margin_text(m: dict) -> str:
    gm_txt = gm_text(m.get("gain_margin", np.inf))
    pm, dm = m.get("phase_margin_deg", np.inf), m.get("delay_margin_s", np.inf)
    pm_txt = "inf" if not np.isfinite(pm) else f"{pm:.1f} deg"
    dm_txt = "inf" if not np.isfinite(dm) else f"{dm * 1e3:.1f} ms"
    return f"GM {gm_txt}, PM {pm_txt}, delay margin {dm_txt}"


def phase_branch(w, ph, wc: float):
    """The unwrapped phase (deg) moved by whole turns so that it lies in (-360, 0] at the gain
    crossover ``wc`` (at the lowest frequency where there is none): the branch on which the
    -180 deg line and the phase margin read as usual (the raw unwrap of a loop with
    integrators can run +90..+270 deg)."""
    ph = np.asarray(ph, float)
    ref = np.interp(np.log(wc), np.log(w), ph) if np.isfinite(wc) and wc > 0 else ph[0]
    return ph - 360.0 * np.ceil(ref / 360.0)


def bode(num, den, margins: dict, *, title: str = ""):
    """Magnitude (dB) and phase (deg) of L(jw); the gain crossover (PM) and the phase
    crossover (GM) marked with the margins ``margins`` (gain_margin, phase_margin_deg,
    delay_margin_s and their frequencies, as the analysis stores them)."""
    w = _freqs(margins)
    L = frequency_response(num, den, w)
    fig, axs = new_figure(2, 1, height=2.8)
    mag, ph = 20 * np.log10(np.abs(L)), np.rad2deg(np.unwrap(np.angle(L)))
    ph = phase_branch(w, ph, margins.get("gain_crossover_freq", np.nan))
    axs[0, 0].semilogx(w, mag, lw=1.3)
    axs[0, 0].axhline(0, color="k", lw=0.6)
    axs[1, 0].semilogx(w, ph, lw=1.3)
    axs[1, 0].axhline(-180, color="k", lw=0.6)
    wc = margins.get("gain_crossover_freq", np.nan)
    if np.isfinite(wc):
        phc = np.interp(np.log(wc), np.log(w), ph)
        for ax in axs[:, 0]:
            ax.axvline(wc, color="C2", ls="--", lw=1)
        axs[1, 0].annotate(
            f"PM {margins['phase_margin_deg']:.1f} deg", (wc, phc), color="C2", fontsize=8,
            xytext=(5, -12), textcoords="offset points",
        )  # fmt: skip
        axs[1, 0].plot([wc, wc], [phc, phc - margins["phase_margin_deg"]], "C2", lw=3)
    wp = margins.get("phase_crossover_freq", np.nan)
    if np.isfinite(wp) and wp > 0:
        mp = np.interp(np.log(wp), np.log(w), mag)
        for ax in axs[:, 0]:
            ax.axvline(wp, color="C3", ls="--", lw=1)
        axs[0, 0].plot([wp, wp], [mp, 0.0], "C3", lw=3)
        axs[0, 0].annotate(
            f"GM {gm_text(margins['gain_margin'])}", (wp, mp), color="C3",
            fontsize=8, xytext=(5, 5), textcoords="offset points",
        )  # fmt: skip
    axs[0, 0].set_ylabel("|L| (dB)")
    axs[1, 0].set_ylabel("phase (deg)")
    axs[1, 0].set_xlabel("frequency (rad/s)")
    for ax in axs[:, 0]:
        ax.grid(True, which="both", alpha=0.3)
    axs[0, 0].set_title((title + "\n" if title else "") + margin_text(margins), fontsize=9)
    return fig


def nyquist(num, den, margins: dict, *, title: str = ""):
    """L(jw) for w > 0 and its mirror, the critical point -1, and the unit circle; the gain
    crossover (PM) and phase crossover (GM) marked."""
    w = _freqs(margins, 2000)
    L = frequency_response(num, den, w)
    fig, axs = new_figure(height=5.0, width=5.8, sharex=False)
    ax = axs[0, 0]
    ax.plot(L.real, L.imag, lw=1.3, label="L(jω), ω > 0")
    ax.plot(L.real, -L.imag, lw=0.8, ls=":", color="C0")
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(t), np.sin(t), color="0.6", lw=0.6)
    ax.plot([-1], [0], "r+", ms=12, mew=2, label="-1")
    wc = margins.get("gain_crossover_freq", np.nan)
    if np.isfinite(wc):
        Lc = frequency_response(num, den, [wc])[0]
        ax.plot([Lc.real], [Lc.imag], "o", color="C2", label=f"|L| = 1 at {wc:.3g} rad/s")
    wp = margins.get("phase_crossover_freq", np.nan)
    if np.isfinite(wp) and wp > 0:
        Lp = frequency_response(num, den, [wp])[0]
        ax.plot([Lp.real], [Lp.imag], "s", color="C3", label=f"phase -180° at {wp:.3g} rad/s")
    r = max(2.0, min(10.0, float(np.nanmax(np.abs(L[np.isfinite(L)]))) if L.size else 2.0))
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title((title + "\n" if title else "") + margin_text(margins), fontsize=9)
    return fig
