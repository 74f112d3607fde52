"""Nguyen's optimal control modification of the direct law (Nguyen, Krishnakumar & Boskovic,
AIAA GNC 2008; Nguyen, Systems & Control Letters 2012), beyond the paper.

W_dot_d = -Gamma beta_d (e^T P b - nu beta_d^T W_d b^T P A^-1 b);  u_d = W_d^T beta_d (10),

with A = -K the tracking-error matrix of the PI loop (Eq. (7), Hurwitz), P its Lyapunov
solution (16) and nu >= 0 the modification parameter. At nu = 0 it is the direct law (15)
without the e-modification. With the project's diagonal gains every axis decouples and
b^T P A^-1 b = diag(-p12 / k_i) = diag(-1 / (2 k_i^2)) (negative definite, as it must be:
its symmetric part is -b^T A^-T Q A^-1 b / 2), so the term is a damping of u_d's own axis.

Linear asymptotic property (docs/analysis.md, "Laws beyond the paper"): as Gamma -> infinity
the bracket vanishes, u_d -> -(k_i / (nu p12)) (e^T P b), and the loop tends to the fixed PI
controller with k_p_bar = k_p + k_i (k_i + 1) / (nu k_p), k_i_bar = k_i (1 + 1/nu).

Bounded linear analysis, per axis: d/dt (W^T beta_d) = -Gamma alpha0 (e^T P b)_i
- Gamma alpha0 nu (p12 / k_i) (W^T beta_d)_i, so g = Gamma alpha0, c = Gamma alpha0 nu p12/k_i.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._fields import NONNEGATIVE, Field
from .._lazy import control, jnp, lazy
from ._base import Coupling, DirectWeights

_direct = lazy("hafc_jax.control._direct")


def error_gain(kp, ki):
    """diag(b^T P A^-1 b) per axis, (3,) (or broadcast): -p12 / k_i with P of (16), Q = I."""
    return -control.pi_lyapunov(kp, ki).p12 / ki


@dataclass(frozen=True)
class OptimalControlModification(DirectWeights):
    name = "ocm"
    fields = (Field("nu", "learning", NONNEGATIVE, "", "ν", "optimal control modification"),)
    reads = ("gamma", "nu", "kp_p", "kp_q", "kp_r", "ki_p", "ki_q", "ki_r")

    def derivative(self, params, state, sig):
        lr, g = params.learning, params.gains
        beta = sig.bases.beta_d
        u = state.W.T @ beta  # beta_d^T W_d, (3,)
        m = error_gain(g.kp, g.ki)
        dW = -lr.gamma * (jnp.outer(beta, sig.ePb) - lr.nu * jnp.outer(beta, u * m))
        return _direct.DirectState(W=dW)

    def coupling(self, p):
        """g = Gamma alpha0, c = Gamma alpha0 nu p12 / k_i."""
        gamma, nu, alpha0, kp, ki = jnp.broadcast_arrays(
            *map(jnp.asarray, (p["gamma"], p["nu"], p["alpha0"], p["kp"], p["ki"]))
        )
        return Coupling(gamma * alpha0, -gamma * alpha0 * nu * error_gain(kp, ki))


LAW = OptimalControlModification()
