"""The paper's direct law (15): sigma-pi weights W_d with the e-modification (Rysdyk & Calise).

W_dot_d = -Gamma (beta_d e^T P b + mu ||e^T P b|| W_d);  u_d = W_d^T beta_d (10). The math is
``control/_direct.py``; this object is its place in the loop and the analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import lazy
from ._base import Coupling, Law

_direct = lazy("hafc_jax.control._direct")
_transition = lazy("hafc_jax.analysis.transition")


@dataclass(frozen=True)
class Direct(Law):
    name = "direct"
    reads = ("gamma", "mu")
    learning_rate = "gamma"
    slot = "direct"

    def init(self, learning, n_basis, n_theta):
        return _direct.init(n_basis)

    def derivative(self, params, state, sig):
        lr = params.learning
        return _direct.derivative(
            _direct.DirectParams(lr.gamma, lr.mu), state, sig.bases.beta_d, sig.ePb
        )

    def control(self, state, bases):
        return _direct.output(state, bases.beta_d)

    def weights(self, state):
        return state.W

    def coupling(self, p):
        """Eqs. (28)/(31): g = Gamma alpha0, c = Gamma mu gamma."""
        return Coupling(*_transition.direct_coupling(p["gamma"], p["mu"], p["alpha0"],
                                                     p["gamma_pe"]))  # fmt: skip


LAW = Direct()
