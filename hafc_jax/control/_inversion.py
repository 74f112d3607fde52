"""Dynamic inversion (3) through the revised model, with a guarded inverse of B_hat."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ..linalg3 import solve3


def guarded_solve(B_hat: Array, rhs: Array, floor: Array) -> Array:
    """Tikhonov-regularised solve: (B^T B + floor^2 I)^-1 B^T rhs.

    Equal to B^-1 rhs to a relative (floor / sigma_min)^2; when B_hat turns (near) singular the
    result stays finite, bounded by |rhs| / (2 floor), and the actuators' position limits clip it.
    Smooth in B_hat, so jax.grad goes through it without the degenerate-SVD problem.
    """
    n = B_hat.shape[-1]
    M = B_hat.T @ B_hat + floor**2 * jnp.eye(n)
    if n == 3:  # the loop's case: closed form, no LAPACK call per batch member (linalg3.py)
        return solve3(M, B_hat.T @ rhs)
    return jnp.linalg.solve(M, B_hat.T @ rhs)


def dynamic_inversion(
    A1_hat: Array,
    A2_hat: Array,
    B_hat: Array,
    omega_dot_desired: Array,
    omega: Array,
    x: Array,
    surfaces_trim: Array,
    floor: Array,
) -> Array:
    """Eq. (3): delta = delta_trim + B_hat^-1 (omega_dot_d - A1_hat omega - A2_hat x)."""
    rhs = omega_dot_desired - A1_hat @ omega - A2_hat @ x
    return surfaces_trim + guarded_solve(B_hat, rhs, floor)
