"""The open-loop modes of a linearised aircraft: short period, phugoid, Dutch roll, roll
subsidence and spiral, with frequency, damping and time constant (``hafc linearize``).

The modes are the eigenvalues of the full 8-state A (V, alpha, beta, p, q, r, phi, theta), so
that a damaged, coupled aircraft's own modes are given. They are named by the decoupled blocks
(the longitudinal and lateral 4 x 4 parts of A): there the two oscillatory longitudinal modes
are the short period (the faster) and the phugoid, the oscillatory lateral one the Dutch roll,
the real lateral ones the roll subsidence (the faster) and the spiral; each full-A eigenvalue
takes the name of the nearest decoupled one (each name once, nearest pairs first). Where the
blocks do not have that shape (an aircraft whose roll and spiral couple into an oscillation,
say) the mode is named by what it is ("oscillatory" / "real"). ``longitudinal_share``: the
eigenvector's share in V (over the true airspeed), alpha, q and theta: how coupled it is.
"""

from __future__ import annotations

import numpy as np

FULL_STATES = ("V", "alpha", "beta", "p", "q", "r", "phi", "theta")
LONGITUDINAL = ("V", "alpha", "q", "theta")


def open_loop_modes(A, lon_A, lat_A, tas_fps: float) -> list[dict]:
    """Modes of the 8-state ``A`` (``FULL_STATES`` order), named by the decoupled ``lon_A``
    (V, alpha, q, theta) and ``lat_A`` (beta, p, r, phi); ``tas_fps`` scales V. Each mode:
    ``name``, ``eigenvalue`` (real, imag; the upper one of a pair), ``oscillatory``,
    ``frequency_radps`` (|s|), ``damping`` (-Re s / |s|), ``time_constant_s`` (-1 / Re s),
    ``longitudinal_share``; sorted fastest first."""
    A = np.asarray(A, float)
    lam, vec = np.linalg.eig(A)
    scale = np.ones(len(FULL_STATES))
    scale[FULL_STATES.index("V")] = 1.0 / max(float(tas_fps), 1e-9)
    lon = np.array([s in LONGITUDINAL for s in FULL_STATES])
    modes = []
    for k, s in enumerate(lam):
        if s.imag < -1e-9:
            continue  # one of each pair
        v = np.abs(vec[:, k] * scale) ** 2
        w = float(abs(s))
        modes.append({
            "eigenvalue": [float(s.real), float(max(s.imag, 0.0))],
            "oscillatory": bool(s.imag > 1e-9),
            "frequency_radps": w,
            "damping": float(-s.real / w) if w > 0 else float("nan"),
            "time_constant_s": float(-1.0 / s.real) if s.real != 0 else float("inf"),
            "longitudinal_share": float(v[lon].sum() / v.sum()),
        })  # fmt: skip
    named = decoupled_names(lon_A, lat_A)
    pairs = sorted(
        (abs(complex(*m["eigenvalue"]) - ref), i, j)
        for i, m in enumerate(modes)
        for j, (_, ref) in enumerate(named)
    )
    taken_m, taken_n = set(), set()
    for _, i, j in pairs:
        if i not in taken_m and j not in taken_n:
            modes[i]["name"] = named[j][0]
            taken_m.add(i)
            taken_n.add(j)
    for m in modes:
        if "name" not in m:
            fam = "longitudinal" if m["longitudinal_share"] >= 0.5 else "lateral"
            m["name"] = f"{fam} {'oscillatory' if m['oscillatory'] else 'real'}"
    return sorted(modes, key=lambda m: -m["frequency_radps"])


def decoupled_names(lon_A, lat_A) -> list[tuple[str, complex]]:
    """The classical modes of the decoupled blocks, where the blocks have their classical
    shape: (name, eigenvalue with Im >= 0)."""
    out = []
    lon = [s for s in np.linalg.eigvals(np.asarray(lon_A, float)) if s.imag > 1e-9]
    if len(lon) == 2:
        fast, slow = sorted(lon, key=lambda s: -abs(s))
        out += [("short period", fast), ("phugoid", slow)]
    lat = np.linalg.eigvals(np.asarray(lat_A, float))
    osc = [s for s in lat if s.imag > 1e-9]
    real = sorted((s for s in lat if abs(s.imag) <= 1e-9), key=lambda s: s.real)
    if len(osc) == 1:
        out.append(("Dutch roll", osc[0]))
    if len(real) == 2:
        out += [("roll subsidence", complex(real[0].real)), ("spiral", complex(real[1].real))]
    return out
