"""The paper's normalised Lyapunov indirect law (17)-(18) on Phi, revising the inversion model.

Phi_dot = -(Lambda / m^2) (Theta e^T P b + eta ||e^T P b|| Phi), m^2 = 1 + r Theta^T Theta; the
revised model is (11)-(13). The math is ``control/_indirect_lyapunov.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import control, lazy
from ._base import Coupling, Law

_ilyap = lazy("hafc_jax.control._indirect_lyapunov")
_transition = lazy("hafc_jax.analysis.transition")


@dataclass(frozen=True)
class Lyapunov(Law):
    name = "lyapunov"
    reads = ("lam", "eta", "r")
    learning_rate = "lam"
    slot = "model"

    def init(self, learning, n_basis, n_theta):
        return _ilyap.init(n_theta)

    def derivative(self, params, state, sig):
        lr = params.learning
        return _ilyap.derivative(
            _ilyap.LyapunovIndirectParams(lr.lam, lr.eta, lr.r), state, sig.Theta, sig.ePb
        )

    def revision(self, state, bases):
        return control.revised_model_increments(state.Phi, bases.basis_values, bases.x_scale)

    def weights(self, state):
        return state.Phi

    def coupling(self, p):
        """Eq. (61): g = Lambda alpha1 / (1 + R alpha1), c = 0."""
        return Coupling(*_transition.indirect_coupling(p["lam"], p["r"], p["alpha1"]))


LAW = Lyapunov()
