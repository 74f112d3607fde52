"""The paper's direct law (15): sigma-pi weights W_d with the e-modification (Rysdyk & Calise).

W_dot_d = -Gamma (beta_d e^T P b + mu ||e^T P b|| W_d);  u_d = W_d^T beta_d (10). The math is
``control/_direct.py``; this object is its place in the loop and the analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import lazy
from ._base import Coupling, DirectWeights

_direct = lazy("hafc_jax.control._direct")
_transition = lazy("hafc_jax.analysis.transition")


@dataclass(frozen=True)
class Direct(DirectWeights):
    name = "direct"
    reads = ("gamma", "mu")

    def derivative(self, params, state, sig):
        lr = params.learning
        return _direct.derivative(
            _direct.DirectParams(lr.gamma, lr.mu), state, sig.bases.beta_d, sig.ePb
        )

    def coupling(self, p):
        """Eqs. (28)/(31): g = Gamma alpha0, c = Gamma mu gamma."""
        return Coupling(*_transition.direct_coupling(p["gamma"], p["mu"], p["alpha0"],
                                                     p["gamma_pe"]))  # fmt: skip


LAW = Direct()
