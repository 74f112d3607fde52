"""Loss of control effectiveness: the linear rate plant of the GTM with its surfaces weakened.

The aircraft is the undamaged GTM linearised about its trim at the run's condition (the linear
plant's ``model = "gtm"`` numbers for damage case 0); the damage is a loss of control
effectiveness, B_damaged = B_nominal diag(lambda), A unchanged: the matched uncertainty of the
adaptive-control literature (the B Lambda of Lavretsky and Wise, "Robust and Adaptive Control",
2013, ch. 9), a fault NASA's geometric damage cases do not isolate. ``damage_case`` picks lambda
from ``EFFECTIVENESS`` (per surface [aileron, elevator, rudder]); these cases are this plant's,
not NASA's wing, tail and rudder damage. The damage blends in at the onset like the linear
plant's (``damage_level``), and the reduced indirect basis should learn [dA1 dA2 dB] =
[0, 0, B_w (diag(lambda) - I)] exactly (``indirect_truth``, from its own matrices).

A plant by the recipe of docs/design.md ("How to add a plant"): this file and its entry in
``PLANTS``; the rest (the flight, the pytree, the controller's model) is the linear plant's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from jax import Array

from .linear import LinearPlant
from .numbers import ConditionNumbers, gtm_condition, gtm_condition_traced

# lambda per damage case: the fraction of each surface's effectiveness left [ail, elev, rud]
EFFECTIVENESS = {
    0: (1.0, 1.0, 1.0),  # undamaged
    1: (1.0, 0.5, 1.0),  # half the elevator
    2: (0.5, 1.0, 1.0),  # half the ailerons
    3: (1.0, 1.0, 0.5),  # half the rudder
    4: (0.5, 0.5, 0.5),  # half of every surface
    5: (1.0, 0.25, 1.0),  # a quarter of the elevator
    6: (0.25, 0.25, 0.25),  # a quarter of every surface
}


def weakened(cn: ConditionNumbers, damage_case: int) -> ConditionNumbers:
    """The undamaged condition's numbers with the case's loss of effectiveness: the damaged
    aircraft is the nominal one (same trim, same A) with B diag(lambda)."""
    lam = np.asarray(EFFECTIVENESS[int(damage_case)])
    return cn._replace(damaged=cn.nominal, A_damaged=cn.A_nominal, B_damaged=cn.B_nominal * lam)


@dataclass(frozen=True)
class EffectivenessPlant(LinearPlant):
    """The linear plant of the undamaged GTM with the loss of control effectiveness of its
    damage case (``EFFECTIVENESS``); its flight is the linear plant's."""

    condition_kind: ClassVar[str] = "effectiveness"  # the key of its conditions' memo

    @classmethod
    def of(cls, structure) -> EffectivenessPlant:
        """Nothing of the structure to read (the aircraft is always the GTM's linearisation)."""
        return cls()

    def solve_condition(self, eas_kt: float, altitude_ft: float, damage_case: int):
        """The undamaged GTM's trim and linearisation at the condition (cached), weakened."""
        return weakened(gtm_condition(eas_kt, altitude_ft, 0), damage_case)

    def traced_condition(self, eas_kt: Array, altitude_ft: Array, damage_case: int):
        """The same inside a trace (the condition differentiable)."""
        return weakened(gtm_condition_traced(eas_kt, altitude_ft, 0), damage_case)
