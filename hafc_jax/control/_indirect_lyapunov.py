"""Normalised Lyapunov indirect adaptive law (17)-(18) as an (init, derivative) pair.

Phi_dot = -(Lambda / m^2) (Theta e^T P b + eta ||e^T P b|| Phi),  m^2 = 1 + Theta^T R Theta with
R = r I (r >= 0 a fixed normalisation weight; r = 0: no normalisation). Eq. (18) prints
"m = 1 + ..." while the text calls it m^2; m^2 = 1 + r Theta^T Theta is the reading the bounded
linear analysis (61), (63) uses (Lambda alpha1 / (1 + R alpha1)); docs/errata.md.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from ._direct import safe_norm


class LyapunovIndirectParams(NamedTuple):
    lam: Array  # learning rate Lambda, (3,) one per axis (or ())
    eta: Array  # e-modification eta, (3,) or ()
    r: Array  # normalisation weight (R = r I), ()


class LyapunovIndirectState(NamedTuple):
    Phi: Array  # (n_theta, 3)


def init(n_theta: int) -> LyapunovIndirectState:
    return LyapunovIndirectState(Phi=jnp.zeros((n_theta, 3)))


def normalisation_sq(r: Array, Theta: Array) -> Array:
    """m^2 = 1 + Theta^T (r I) Theta."""
    return 1.0 + r * jnp.sum(Theta**2)


def derivative(
    params: LyapunovIndirectParams, state: LyapunovIndirectState, Theta: Array, ePb: Array
) -> LyapunovIndirectState:
    """Eq. (17)."""
    norm = safe_norm(ePb)
    m2 = normalisation_sq(params.r, Theta)
    dPhi = -(params.lam / m2) * (jnp.outer(Theta, ePb) + params.eta * norm * state.Phi)
    return LyapunovIndirectState(Phi=dPhi)
