"""The saved history's outputs, one declaration each: a function of the run at a step time (the
first RK4 stage's signals, the slots' weights), its units and long name. ``closed_loop.History``
is generated from ``HISTORY`` (in its order); the results files label the ``history_*`` datasets
with these units and names. Sampled every ``save_every`` steps (docs/controller.md, "Metrics").

Adding an output is one line here: a name, its units, its long name and its ``sample``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from .._lazy import jnp


class Sample(NamedTuple):
    """What an output may read at a step time t_k."""

    t: Any  # t_k, s
    sig: Any  # closed_loop's Signals at t_k (``Step.sig``)
    W: Any  # the direct slot's weights (46, 3)
    Phi: Any  # the model slot's weights (n_theta, 3)
    selected: Any  # ((W rows, cols), (Phi rows, cols)) of the selected entries


class Output(NamedTuple):
    name: str
    units: str
    long_name: str
    sample: Callable[[Sample], Any]


def _pair(a, index):
    return jnp.stack([a[index[0]], a[index[1]]])


HISTORY = (
    Output("t", "s", "time of the sample", lambda s: s.t),
    Output("omega", "rad/s", "body rates [p, q, r] (the plant's, without gyro noise)",
           lambda s: s.sig.omega),
    Output("omega_ref", "rad/s", "reference-model rates [p, q, r]", lambda s: s.sig.omega_m),
    Output("x", "ft/s, rad, rad",
           "trim-state deviations [V - V0 (ft/s), alpha - alpha0 (rad), beta - beta0 (rad)]",
           lambda s: s.sig.x),
    Output("surfaces", "rad", "applied surface positions [aileron, elevator, rudder]",
           lambda s: s.sig.applied),
    Output("command", "rad/s", "pilot rate command [p, q, r]", lambda s: s.sig.command),
    Output("weights_direct_selected", "1", "direct weights [W_{q,q}, W_{q,delta_e}]",
           lambda s: _pair(s.W, s.selected[0])),
    Output("weights_indirect_selected", "1",
           "indirect weights: the Phi entries of [dA1_hat[q,q], dB_hat[q,delta_e]]",
           lambda s: _pair(s.Phi, s.selected[1])),
    Output("u_direct", "rad/s^2", "direct adaptive signal u_d = W_d^T beta_d [p, q, r]",
           lambda s: s.sig.u_d),
)  # fmt: skip
