"""The aircraft loop's delay margin as the tuner's constraint: ``[tune] predictor =
"closed_loop"`` (issue 20 item 2).

With it, ``min_delay_margin_s`` constrains ``aircraft_delay_margin_s``: the delay margin of one
delay on all three surfaces of the run's linearised closed loop (``analysis.aircraft_loop``:
the scenario's own aircraft at its trim, actuators, nominal inversion, PI and the laws' bounded
linear models, the axes coupled), 0 where that loop is unstable. The paper's analysis
(``predictor = "paper"``, the default) is the per-axis loop at the plant input.

How its gradient is had. The loop depends on the learning rates only through the couplings
``(g, c)`` of each axis (``analysis.coupling``), which come from the rates and the PE levels the
run measured. The jitted gradient function returns the six couplings and their Jacobians with
respect to the tuned coordinates (``objective.COUPLING_QUANTITIES``: through the simulation, as
the paper's margin is); on the host the margin and its sensitivity to the couplings come from
``analysis.aircraft_delay`` (the implicit function theorem at the crossing); the chain rule
joins them: ``d tau / d x = sum_k d tau / d theta_k  d theta_k / d x``.

So the tuned parameters must not move the loop in any other way: the gains, the inversion
floor, the actuator lag, the delay and the flight condition are refused
(``spec.CLOSED_LOOP_FIXED``).
"""

from __future__ import annotations

import numpy as np

from ..analysis import aircraft_delay
from ..closed_loop import linear_loop_numbers, parts_of_numbers
from .objective import COUPLING_QUANTITIES

QUANTITY = "aircraft_delay_margin_s"


def traced_quantities(quantities: tuple[str, ...]) -> tuple[str, ...]:
    """The quantities the gradient function computes: ``QUANTITY`` as the six couplings."""
    out: list[str] = []
    for q in quantities:
        out += list(COUPLING_QUANTITIES) if q == QUANTITY else [q]
    return tuple(out)


class AircraftMargin:
    """The constraint's numbers for a fixed batch of run rows (their trims, gains, actuators):
    ``margin(g, c)`` and ``assemble`` the traced values into the spec's quantities."""

    def __init__(self, config, run):
        self.numbers = linear_loop_numbers(config, run)

    def _build(self, g, c):
        return parts_of_numbers(self.numbers, g, c)[0]

    def _ok(self, g, c):
        fin = np.all(np.isfinite(g) & np.isfinite(c), axis=-1)
        return np.asarray(self.numbers.converged) & fin

    def margin(self, g, c) -> np.ndarray:
        """The delay margin (N,) at the couplings ``(g, c)`` (N, 3) each; 0 for a row without a
        loop (no trim, non-finite PE levels)."""
        g, c = np.asarray(g, np.float64), np.asarray(c, np.float64)
        tau, _ = aircraft_delay.delay_margin(self._build(g, c))
        return np.where(self._ok(g, c), tau, 0.0)

    def margin_and_gradient(self, g, c):
        """``(tau (N,), dtau_dg (N, 3), dtau_dc (N, 3))``."""
        g, c = np.asarray(g, np.float64), np.asarray(c, np.float64)
        tau, _, dg, dc = aircraft_delay.delay_margin_sensitivity(self._build, g, c)
        ok = self._ok(g, c)
        return np.where(ok, tau, 0.0), dg * ok[:, None], dc * ok[:, None]

    def assemble(self, quantities, vals, jac):
        """``(vals (N, k), jac (N, k, n))`` in ``quantities`` from the gradient function's
        ``traced_quantities(quantities)`` columns."""
        traced = traced_quantities(quantities)
        cols = [traced.index(q) for q in COUPLING_QUANTITIES] if QUANTITY in quantities else []
        out_v, out_j = [], []
        if cols:
            theta, dtheta = vals[:, cols], jac[:, cols, :]  # (N, 6), (N, 6, n)
            tau, dg, dc = self.margin_and_gradient(theta[:, :3], theta[:, 3:])
            dtau = np.einsum("nk,nkp->np", np.concatenate([dg, dc], -1), dtheta)
        for q in quantities:
            if q == QUANTITY:
                out_v.append(tau)
                out_j.append(dtau)
            else:
                i = traced.index(q)
                out_v.append(vals[:, i])
                out_j.append(jac[:, i, :])
        return np.stack(out_v, -1), np.stack(out_j, -2)
