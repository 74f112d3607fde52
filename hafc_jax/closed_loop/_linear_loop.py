"""The numbers of a run's linearised closed loop (``analysis.aircraft_loop``), host side.

For every row of a batch of ``RunParams``: the aircraft the run flies linearised at its own trim
(``ConditionNumbers.A_damaged``, ``B_damaged``: the damaged aircraft about the damaged trim, the
nominal one for case 0; on the linear plant its damaged matrices), the controller's nominal
model (``A_nominal``, ``B_nominal`` in rate form, as ``_numbers.plant_and_model`` gives the
inversion), the guarded inverse's floor, the gains, the actuator lag and the delay on the
surface commands. A sampled controller's zero-order hold is counted as half a step of delay
(its phase lag; the hold's gain ``sinc`` is left out). Where the damage comes on later
(``damage_onset_s > 0``) the run starts in the nominal trim but flies the damaged aircraft
after the onset, which is the aircraft linearised here.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import parameters as names
from ..analysis import aircraft_loop
from ..plant.linear import RATES, XSTATES
from ._config import SimConfig
from ._params import RunParams
from ._simulate import inputs


class LinearLoopNumbers(NamedTuple):
    """Arrays with the batch's leading axis (N,)."""

    A: np.ndarray  # (N, 8, 8) the aircraft about its trim
    B: np.ndarray  # (N, 8, 3) per rad of surface
    A1s: np.ndarray  # (N, 3, 3) the inversion's model (Eq. (1))
    A2s: np.ndarray
    Bs: np.ndarray
    floor: np.ndarray  # (N,) absolute floor of the guarded inverse
    kp: np.ndarray  # (N, 3)
    ki: np.ndarray  # (N, 3)
    tau_s: np.ndarray  # (N,) actuator time constant (0: ideal actuators)
    delay_s: np.ndarray  # (N,) delay on the surface commands (with the hold's half step)
    converged: np.ndarray  # (N,) bool: the run's trims converged


def _column(rp: RunParams, name: str, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(getattr(rp, name), np.float64), (n,))


def _axes(rp: RunParams, stem: str, n: int) -> np.ndarray:
    return np.stack([_column(rp, k, n) for k in names.AXIS_GROUPS[stem]], -1)


def linear_loop_numbers(config: SimConfig, rp: RunParams) -> LinearLoopNumbers:
    """The linearised loop's numbers of every row of ``rp`` (leaves (N,) or scalars)."""
    rows = [np.asarray(x) for x in (rp.eas_kt, rp.altitude_ft, rp.damage_case)]
    n = max(int(np.size(x)) for x in rows)
    rp = rp._replace(**{k: np.broadcast_to(np.asarray(getattr(rp, k)), (n,)) for k in
                        ("eas_kt", "altitude_ft", "damage_case")})  # fmt: skip
    _, _, cn = inputs(config, rp)
    A_nom, B_nom = np.asarray(cn.A_nominal), np.asarray(cn.B_nominal)
    Bs = B_nom[:, RATES, :]
    floor = _column(rp, "inversion_floor", n) * np.linalg.norm(Bs, axis=(-2, -1))
    tau = _column(rp, "actuator_tau_s", n) if config.actuator == "first_order" else np.zeros(n)
    delay = _column(rp, "delay_s", n).copy()
    if config.controller == "sampled":
        delay = delay + 0.5 * config.dt
    return LinearLoopNumbers(
        A=np.asarray(cn.A_damaged), B=np.asarray(cn.B_damaged), A1s=A_nom[:, RATES, RATES],
        A2s=A_nom[:, RATES, XSTATES], Bs=Bs, floor=floor, kp=_axes(rp, "kp", n),
        ki=_axes(rp, "ki", n), tau_s=tau, delay_s=delay,
        converged=np.asarray(cn.converged, bool),
    )  # fmt: skip


def loop_parts_of_runs(config: SimConfig, rp: RunParams, g, c):
    """``(aircraft_loop.LoopParts, ok)`` of every row of ``rp`` with the laws' coupling
    ``(g, c)`` ((N, 3) each, ``analysis.coupling``); see ``parts_of_numbers``."""
    return parts_of_numbers(linear_loop_numbers(config, rp), g, c)


def parts_of_numbers(num: LinearLoopNumbers, g, c):
    """``(aircraft_loop.LoopParts, ok)`` of every row of ``num`` with the coupling ``(g, c)``
    ((N, 3) each). A row whose trim failed or whose coupling is not finite gets another row's
    numbers as a stand-in (``ok`` False: discard its results); ValueError where no row is ok."""
    n = num.A.shape[0]
    g, c = (np.broadcast_to(np.asarray(x, np.float64), (n, 3)) for x in (g, c))
    # a trim that failed, or a run whose PE levels are not finite (a nonfinite run's): no loop
    bad = ~num.converged | ~np.all(np.isfinite(g) & np.isfinite(c), axis=-1)
    if bad.all():
        raise ValueError("no run trims with finite PE levels: no linearised loop")
    if bad.any():
        good = int(np.flatnonzero(~bad)[0])
        num = LinearLoopNumbers(*(np.where(_row_mask(bad, x), x[good], x) for x in num))
        g, c = (np.where(bad[:, None], x[good], x) for x in (g, c))
    ctrl = aircraft_loop.controller_part(num.A1s, num.A2s, num.Bs, num.floor, num.kp, num.ki, g, c)
    parts = aircraft_loop.loop_parts(num.A, num.B, ctrl, num.tau_s, num.delay_s)
    return parts, ~bad


def _row_mask(mask, x):
    return mask.reshape(mask.shape + (1,) * (np.ndim(x) - 1))
