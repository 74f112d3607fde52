"""Every margin of the linearised closed loop of a batch of runs (issue 20): the prediction that
sees the aircraft, beside the paper's per-axis analysis.

``analyse(parts)`` for ``aircraft_loop.LoopParts`` with a leading batch axis (N,):

- loop-at-a-time gain, phase and delay margins broken at each actuator input (aileron,
  elevator, rudder) and at each rate sensor (p, q, r), (N, 3) each;
- disk margins (balanced, skew 0) at the inputs: loop at a time (N, 3) and simultaneous (N,);
- the delay margin of one delay on all three surfaces (what the simulation's ``delay_s`` is),
  with its frequency, (N,): the predicted delay margin of the run;
- the closed-loop eigenvalues, their largest real part and the dominant mode (the rightmost
  eigenvalue away from the origin: the attitude angles that no loop reads sit at s = 0).

Rows are analysed in chunks of ``CHUNK`` (the frequency responses are (rows, frequencies, n, n)
complex arrays). NumPy on the CPU, like the rest of the analysis; not differentiable.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import aircraft_loop as al
from . import mimo_margins as mm

CHUNK = 32
ZERO_MODE = 1e-6  # |lambda| below this (1/s): a structural mode at the origin, not dominant
STABLE_TOL = 1e-7  # largest real part (1/s) counted as stable (the modes at the origin, rounded)


class AircraftMargins(NamedTuple):
    inputs: mm.LoopMargins  # (N, 3) at [aileron, elevator, rudder]
    rates: mm.LoopMargins  # (N, 3) at [p, q, r]
    disk: mm.DiskMargins  # (N, 3) loop at a time, at the inputs
    disk_simultaneous: mm.DiskMargins  # (N,)
    delay_margin_s: np.ndarray  # (N,) one delay on every surface
    delay_margin_freq: np.ndarray  # (N,)
    growth_rate: np.ndarray  # (N,) largest real part of the closed-loop eigenvalues, 1/s
    closed_loop_stable: np.ndarray  # (N,) growth_rate <= STABLE_TOL
    dominant_real: np.ndarray  # (N,) the dominant mode
    dominant_imag: np.ndarray  # (N,) (>= 0)
    eig_real: np.ndarray  # (N, n) closed-loop eigenvalues, by real part descending
    eig_imag: np.ndarray


def _rows(parts: al.LoopParts, rows) -> al.LoopParts:
    return al.LoopParts(*(x[rows] for x in parts))


def _responder(parts: al.LoopParts, where: str):
    def response(rows, w):
        return al.loop_response(_rows(parts, rows), w, where)

    return response


def _eigen(parts: al.LoopParts):
    lam = np.linalg.eigvals(al.closed_loop_matrix(parts))
    order = np.argsort(-lam.real, axis=-1, kind="stable")
    lam = np.take_along_axis(lam, order, -1)
    growth = np.max(lam.real, -1)
    away = np.where(np.abs(lam) > ZERO_MODE, lam.real, -np.inf)
    k = np.argmax(away, -1)
    dom = np.take_along_axis(lam, k[:, None], -1)[:, 0]
    return lam, growth, dom


def _analyse_chunk(parts: al.LoopParts, w) -> AircraftMargins:
    n = parts.Ap.shape[0]
    P, K = al.part_responses(parts, w)  # once on the grid for every margin
    L_in, L_rates = al.loop_of(P, K, "inputs"), al.loop_of(P, K, "rates")
    inputs = mm.loop_at_a_time(_responder(parts, "inputs"), n, 3, w, L_in)
    rates = mm.loop_at_a_time(_responder(parts, "rates"), n, 3, w, L_rates)
    disk, disk_sim = mm.disk_margins(L_in, w)
    dm, dm_w = mm.common_delay_margin(_responder(parts, "inputs"), n, w, L_in)
    lam, growth, dom = _eigen(parts)
    return AircraftMargins(
        inputs=inputs, rates=rates, disk=disk, disk_simultaneous=disk_sim, delay_margin_s=dm,
        delay_margin_freq=dm_w, growth_rate=growth, closed_loop_stable=growth <= STABLE_TOL,
        dominant_real=dom.real, dominant_imag=np.abs(dom.imag), eig_real=lam.real,
        eig_imag=lam.imag,
    )  # fmt: skip


def analyse(parts: al.LoopParts, w=mm.W_GRID, chunk: int = CHUNK) -> AircraftMargins:
    """The margins of every row of ``parts`` (module docstring)."""
    n = parts.Ap.shape[0]
    pieces = [_analyse_chunk(_rows(parts, slice(i, i + chunk)), w) for i in range(0, n, chunk)]
    return _concatenate(pieces)


def _concatenate(pieces):
    first = pieces[0]
    out = {}
    for name, value in first._asdict().items():
        if isinstance(value, tuple):  # a LoopMargins or DiskMargins
            columns = zip(*(getattr(p, name) for p in pieces), strict=True)
            out[name] = type(value)(*(np.concatenate(c) for c in columns))
        else:
            out[name] = np.concatenate([getattr(p, name) for p in pieces])
    return AircraftMargins(**out)


def flatten(result: AircraftMargins) -> dict[str, np.ndarray]:
    """Named arrays for a file: ``inputs_<margin>``, ``rates_<margin>``, ``disk_<field>``,
    ``disk_simultaneous_<field>`` and the rest by their own names."""
    out = {}
    for name, value in result._asdict().items():
        if isinstance(value, tuple):
            for field, arr in value._asdict().items():
                out[f"{name}_{field}"] = np.asarray(arr, np.float64)
        else:
            out[name] = np.asarray(value, np.float64)
    return out


_GROUP_TEXT = {
    "inputs": "loop at a time broken at each actuator input (aileron, elevator, rudder)",
    "rates": "loop at a time broken at each rate sensor (p, q, r)",
    "disk": "disk margin (skew 0), loop at a time at each actuator input",
    "disk_simultaneous": "disk margin (skew 0), all three actuator inputs at once",
}
_FIELD_TEXT = {
    "gain_margin": "gain margin (absolute; inf: no phase crossover)",
    "phase_crossover_freq": "frequency of the gain margin, rad/s (0: at w = 0; nan: none)",
    "phase_margin_deg": "phase margin, deg (inf: no gain crossover)",
    "gain_crossover_freq": "frequency of the phase margin, rad/s (nan: none)",
    "delay_margin_s": "delay margin min_k PM_k/w_k over gain crossovers, s",
    "delay_margin_freq": "frequency of the delay margin, rad/s",
    "margin": "disk margin alpha = 1/max_w mu(S - I/2) (the disk's size)",
    "gain_margin_db": "disk-based gain margin, dB",
    "freq": "frequency of the disk margin, rad/s",
}
_OWN_TEXT = {
    "delay_margin_s": "delay margin of one delay on all three surfaces (the run's delay_s), s",
    "delay_margin_freq": "frequency of that delay margin, rad/s",
    "growth_rate": "largest real part of the closed-loop eigenvalues, 1/s",
    "closed_loop_stable": "1 if the growth rate is at most STABLE_TOL (1e-7 1/s)",
    "dominant_real": "real part of the dominant mode (rightmost away from s = 0), 1/s",
    "dominant_imag": "imaginary part of the dominant mode, rad/s",
    "eig_real": "real parts of the closed-loop eigenvalues, 1/s (descending)",
    "eig_imag": "imaginary parts of the closed-loop eigenvalues, rad/s",
}


def field_text(name: str) -> str:
    """The long name of a ``flatten`` field."""
    if name in _OWN_TEXT:
        return f"aircraft's closed loop: {_OWN_TEXT[name]}"
    for group in sorted(_GROUP_TEXT, key=len, reverse=True):
        if name.startswith(group + "_"):
            field = name[len(group) + 1 :]
            return f"aircraft's closed loop, {_GROUP_TEXT[group]}: {_FIELD_TEXT[field]}"
    raise KeyError(name)
