"""The dead-zone modification of the direct law, beyond the paper: the continuous dead zone
(Slotine & Coetsee 1986; Ioannou & Sun, *Robust Adaptive Control*, 1996, sec. 8.5.4) of Peterson
& Narendra's (1982) discontinuous one, per axis:

W_dot_d = -Gamma beta_d (s(e^T P b) * e^T P b);  u_d = W_d^T beta_d (10),
s(v)_i = max(0, |v_i| - delta) / |v_i|,

so s(v)_i v_i = v_i - delta sign(v_i) outside the zone |v_i| <= delta and 0 inside it: an axis
stops learning while its own error is within the zone (noise, turbulence and the small residual
of a good model no longer drive the weights), and outside it learns from v_i - delta sign(v_i),
at the full incremental rate (slope 1). At delta = 0, s = 1 exactly wherever v_i != 0 (and the
product is 0 where v_i = 0): the direct law (15) without the e-modification, bitwise for finite
values up to the sign of zeros (the direct law adds 0 * ||e^T P b|| W).

Bounded linear analysis, per axis: inside the zone the adaptive loop is open (g = 0, the PI
loop's margins); outside it the incremental law is d(s(v) v)/dv = 1, the direct law at mu = 0:
g = Gamma alpha0, c = 0. The analysis reports the latter, the one that sets the margin while
the law learns (docs/analysis.md, "Laws beyond the paper").
"""

from __future__ import annotations

from dataclasses import dataclass

from .._fields import NONNEGATIVE, Field
from .._lazy import jnp, lazy
from ._base import Coupling, DirectWeights

_direct = lazy("hafc_jax.control._direct")
_transition = lazy("hafc_jax.analysis.transition")


def zone_scale(v, delta):
    """s(v) per element: max(0, |v| - delta) / |v|, 0 at v = 0 (finite gradients there)."""
    a = jnp.abs(v)
    out = a > delta
    return jnp.where(out, (a - delta) / jnp.where(out, a, 1.0), 0.0)


@dataclass(frozen=True)
class DeadZone(DirectWeights):
    name = "deadzone"
    fields = (Field("deadzone", "learning", NONNEGATIVE, "", "δ₀", "dead-zone width on |e^T P b|"),)
    reads = ("gamma", "deadzone")

    def derivative(self, params, state, sig):
        lr = params.learning
        v = sig.ePb * zone_scale(sig.ePb, lr.deadzone)
        return _direct.DirectState(W=-lr.gamma * jnp.outer(sig.bases.beta_d, v))

    def coupling(self, p):
        """Outside the zone, the direct law's at mu = 0: g = Gamma alpha0, c = 0."""
        return Coupling(*_transition.direct_coupling(p["gamma"], 0.0, p["alpha0"],
                                                     p["gamma_pe"]))  # fmt: skip


LAW = DeadZone()
