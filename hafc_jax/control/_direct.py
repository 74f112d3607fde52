"""Direct adaptive law (15) (Rysdyk & Calise, with e-modification) as an (init, derivative) pair.

W_dot_d = -Gamma (beta_d e^T P b + mu ||e^T P b|| W_d);  u_d = W_d^T beta_d (10).
The law is continuous; the closed loop integrates ``derivative`` with the plant (RK4) or, in the
sampled controller, by one forward-Euler step a sample.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array


def fixed_order_sum(x: Array) -> Array:
    """The sum of every element of ``x`` in one fixed order: the flattened vector, zero-padded
    to a power of two, halved by elementwise adds. XLA's own reduction of a vmapped 2-D sum
    rounds differently for different row counts (closed_loop/_devices.py); elementwise adds
    give every row the same bytes in any batch."""
    v = jnp.ravel(x)
    n = v.shape[0]
    if n <= 1:
        return v.sum()
    size = 1 << (n - 1).bit_length()
    v = jnp.pad(v, (0, size - n))
    while v.shape[0] > 1:
        half = v.shape[0] // 2
        v = v[:half] + v[half:]
    return v[0]


def safe_norm(x: Array) -> Array:
    """Frobenius norm with a finite gradient at 0 (the e-modification starts at e = 0); its sum
    in a fixed order (``fixed_order_sum``)."""
    n2 = fixed_order_sum(x**2)
    pos = n2 > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, n2, 1.0)), 0.0)


class DirectParams(NamedTuple):
    gamma: Array  # learning rate Gamma, (3,) one per axis (or () for all three)
    mu: Array  # e-modification mu, (3,) or ()


class DirectState(NamedTuple):
    W: Array  # (n_basis, 3)


def init(n_basis: int) -> DirectState:
    return DirectState(W=jnp.zeros((n_basis, 3)))


def output(state: DirectState, beta_d: Array) -> Array:
    """u_d = W_d^T beta_d (3,)."""
    return state.W.T @ beta_d


def derivative(params: DirectParams, state: DirectState, beta_d: Array, ePb: Array) -> DirectState:
    """Eq. (15). ``ePb`` = e^T P b (3,)."""
    norm = safe_norm(ePb)
    dW = -params.gamma * (jnp.outer(beta_d, ePb) + params.mu * norm * state.W)
    return DirectState(W=dW)
