"""The sigma-modification (Ioannou & Kokotovic 1983) of the direct law, beyond the paper.

W_dot_d = -Gamma (beta_d e^T P b + sigma W_d);  u_d = W_d^T beta_d (10). A constant leakage
(the e-modification of (15) scales it by ||e^T P b||): the weights stay bounded without
persistent excitation, at the price of a bias (they decay towards zero where e = 0).

Bounded linear analysis, per axis (as (28)/(31) for the e-modification): d/dt (W^T beta_d) =
-Gamma alpha0 (e^T P b)_i - Gamma sigma (W^T beta_d)_i, so g = Gamma alpha0, c = Gamma sigma
(docs/analysis.md, "Laws beyond the paper").
"""

from __future__ import annotations

from dataclasses import dataclass

from .._fields import NONNEGATIVE, Field
from .._lazy import jnp, lazy
from ._base import Coupling, DirectWeights

_direct = lazy("hafc_jax.control._direct")


@dataclass(frozen=True)
class SigmaModification(DirectWeights):
    name = "sigma"
    fields = (Field("sigma", "learning", NONNEGATIVE, "", "σ", "sigma-modification"),)
    reads = ("gamma", "sigma")

    def derivative(self, params, state, sig):
        lr = params.learning
        dW = -lr.gamma * (jnp.outer(sig.bases.beta_d, sig.ePb) + lr.sigma * state.W)
        return _direct.DirectState(W=dW)

    def coupling(self, p):
        """g = Gamma alpha0, c = Gamma sigma."""
        gamma, sigma, alpha0 = jnp.broadcast_arrays(
            *map(jnp.asarray, (p["gamma"], p["sigma"], p["alpha0"]))
        )
        return Coupling(gamma * alpha0, gamma * sigma)


LAW = SigmaModification()
