"""The paper's recursive-least-squares indirect law (22)-(24) on Phi and its covariance R.

Phi_dot = -(1/m^2) R Theta (Theta^T Phi - eps_hat^T), R_dot = -(1/m^2) R Theta Theta^T R
(symmetrised), R(0) = r I; eps_hat (24) against the nominal model. The math is
``control/_rls.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import control, jnp, lazy
from ._base import Coupling, Law

_rls = lazy("hafc_jax.control._rls")
_transition = lazy("hafc_jax.analysis.transition")


@dataclass(frozen=True)
class RLS(Law):
    name = "rls"
    reads = ("r",)
    learning_rate = None  # R(0) is not a rate: the hybrid's root locus varies Gamma
    slot = "model"

    def init(self, learning, n_basis, n_theta):
        return _rls.init(_rls.RLSParams(r=learning.r), n_theta)

    def derivative(self, params, state, sig):
        A1s, A2s, Bs = sig.nominal
        eps_hat = _rls.modelling_error(sig.omega_dot_hat, A1s, A2s, Bs, sig.omega, sig.x,
                                       sig.surf_dev)  # fmt: skip
        d = _rls.derivative(state, sig.Theta, eps_hat)
        return _rls.RLSState(Phi=d.Phi, R=0.5 * (d.R + d.R.T))

    def revision(self, state, bases):
        return control.revised_model_increments(state.Phi, bases.basis_values, bases.x_scale)

    def weights(self, state):
        return state.Phi

    def coupling(self, p):
        """Eqs. (70), (72): the adaptive signal's self-damping c = R alpha1 / (1 + R alpha1)."""
        c = _transition.rls_rate(p["r"], p["alpha1"])
        return Coupling(jnp.zeros_like(c), c)


LAW = RLS()
