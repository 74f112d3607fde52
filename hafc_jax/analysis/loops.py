"""Loop transfer functions ``H(s) = num(s)/den(s)`` whose ``1 + H = 0`` is ``det(sI - A)``.

Coefficients are highest power first, shape ``(..., 4)`` (zero-padded), ready for
``margins``. Where the loop is broken changes the margins (not the closed loop):

- ``loop_learning_rate`` (eqs. (37)-(38), (64), and the RLS counterpart): the loop whose
  gain is the learning rate, ``H = (chi - chi_0) / chi_0`` with ``chi_0`` the
  characteristic polynomial at zero learning rate. For the direct law this is the
  paper's ``C(s) / (s^2 + k_p s + k_i)`` (37)-(38), for the indirect law (64); for hybrid
  RLS ``Gamma alpha0 (p22 s + p12) / ((s + c)(s^2 + k_p s + k_i))``. Its root locus in the
  learning rate is Figs. 8, 9, 12, 15.
- ``loop_adaptive_signal``: broken at the adaptive signal ``w``,
  ``g (p22 s + p12) / ((s + c)(s^2 + k_p s + k_i))``.
- ``loop_plant_input``: broken at the rate plant's input (where a transport delay on the
  control surfaces acts): controller ``k_p + k_i/s + g (p22 s + p12)/(s (s + c))`` times
  the integrator plant ``1/s``.
"""

import jax.numpy as jnp

from .coupling import coupling_of, learning_rate_of
from .lyapunov import pi_lyapunov
from .transition import characteristic_polynomial


def _pi_poly(kp, ki):
    return jnp.stack([jnp.ones_like(kp), kp, ki], -1)


def loop_adaptive_signal(kp, ki, g, c):
    """``g (p22 s + p12) / ((s + c)(s^2 + k_p s + k_i))`` -> ``(num, den)``, each ``(..., 4)``."""
    kp, ki, g, c = jnp.broadcast_arrays(*map(jnp.asarray, (kp, ki, g, c)))
    p = pi_lyapunov(kp, ki)
    z = jnp.zeros_like(kp)
    num = jnp.stack([z, z, g * p.p22, g * p.p12], -1)
    den = jnp.stack([jnp.ones_like(kp), kp + c, ki + c * kp, c * ki], -1)
    return num, den


def loop_plant_input(kp, ki, g, c):
    """Loop at the plant input: ``((k_p s + k_i)(s + c) + g (p22 s + p12)) / (s^2 (s + c))``."""
    kp, ki, g, c = jnp.broadcast_arrays(*map(jnp.asarray, (kp, ki, g, c)))
    p = pi_lyapunov(kp, ki)
    z = jnp.zeros_like(kp)
    num = jnp.stack([z, kp, ki + kp * c + g * p.p22, ki * c + g * p.p12], -1)
    den = jnp.stack([jnp.ones_like(kp), c, z, z], -1)
    return num, den


def loop_direct(kp, ki, gamma, mu, alpha0, gamma_pe):
    """Eqs. (37)-(38): ``H = C(s) / (s^2 + k_p s + k_i)``,
    ``C(s) = Gamma [mu gamma s + (mu gamma k_p + alpha0 p22) + (mu gamma k_i + alpha0 p12)/s]``.
    """
    kp, ki, gamma, mu, alpha0, gamma_pe = jnp.broadcast_arrays(
        *map(jnp.asarray, (kp, ki, gamma, mu, alpha0, gamma_pe))
    )
    chi = characteristic_polynomial(kp, ki, gamma * alpha0, gamma * mu * gamma_pe)
    den = jnp.concatenate([_pi_poly(kp, ki), jnp.zeros_like(kp)[..., None]], -1)  # s(s^2+..)
    return chi - den, den


def loop_indirect(kp, ki, lam, r, alpha1):
    """Eq. (64): ``H = Lambda alpha1/(1 + R alpha1) (p22 + p12/s) / (s^2 + k_p s + k_i)``."""
    return loop_direct(kp, ki, lam * alpha1 / (1.0 + r * alpha1), 0.0, 1.0, 0.0)


def loop_hybrid_rls(kp, ki, gamma, alpha0, r, alpha1):
    """RLS counterpart of (37)/(64) from (73), gain Gamma:
    ``Gamma alpha0 (p22 s + p12) / ((s + c)(s^2 + k_p s + k_i))``, ``c = R a1/(1 + R a1)``.
    """
    c = r * alpha1 / (1.0 + r * alpha1)
    return loop_adaptive_signal(kp, ki, gamma * alpha0, c)


def loop_learning_rate(law, kp, ki, **p):
    """The learning-rate loop of ``law`` (see module docstring) -> ``(num, den)``: a paper
    case by its printed form, a tuple of law names (``coupling.py``) as
    ``H = (chi - chi_0) / chi_0`` with ``chi_0`` at its learning rate 0. ``p``: ``gamma``,
    ``mu``, ``lam``, ``r`` (default 0), ``alpha0``, ``alpha1``, ``gamma_pe`` (default 1) and the
    laws' own learning parameters."""
    p = {"gamma": 0.0, "mu": 0.0, "lam": 0.0, "r": 0.0, "alpha0": 1.0, "alpha1": 1.0,
         "gamma_pe": 1.0, **p}  # fmt: skip
    if not isinstance(law, str):
        return loop_of_laws(law, kp, ki, p)
    gamma, mu, lam, r = p["gamma"], p["mu"], p["lam"], p["r"]
    alpha0, alpha1, gamma_pe = p["alpha0"], p["alpha1"], p["gamma_pe"]
    if law == "direct":
        return loop_direct(kp, ki, gamma, mu, alpha0, gamma_pe)
    if law == "indirect":
        return loop_indirect(kp, ki, lam, r, alpha1)
    if law == "hybrid_rls":
        return loop_hybrid_rls(kp, ki, gamma, alpha0, r, alpha1)
    raise ValueError(f"unknown law {law!r}")


def loop_of_laws(law, kp, ki, p):
    """The learning-rate loop of any combination with an analysis (``coupling.case_of``):
    ``H = (chi - chi_0) / chi_0``, ``chi_0`` the characteristic polynomial at the combination's
    learning rate 0 (what the other laws damp stays in it, as for hybrid RLS)."""
    p = {**p, "kp": kp, "ki": ki}
    g, c = coupling_of(law, p)
    g0, c0 = coupling_of(law, {**p, learning_rate_of(law): jnp.zeros_like(jnp.asarray(g))})
    chi = characteristic_polynomial(kp, ki, g, c)
    chi0 = characteristic_polynomial(kp, ki, g0, c0)
    return chi - chi0, chi0
