"""Closed-form 3 x 3 linear solves, for the loop's hot path.

``jnp.linalg.solve`` on a 3 x 3 system lowers to LAPACK ``getrf`` + ``trsm`` custom calls on the
CPU; under ``vmap`` they run one small factorisation per batch member, the costliest operations
of the closed-loop step (docs/benchmarks.md, "What each change bought"). Here the solve is
Cramer's rule with the adjugate, x = adj(A) b / det(A): a few dozen fused, vectorised flops, and
differentiable like any other expression. Accurate to a few ulps times cond(A) for the matrices
it serves: the GTM's inertia (cond ~ 3) and the guarded inversion matrix
B^T B + floor^2 I (cond bounded by the floor). Checked against ``numpy.linalg.solve`` in
tests/test_linalg3.py.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array


def adjugate3(a: Array) -> Array:
    """The adjugate (transposed cofactor matrix) of ``a`` (..., 3, 3)."""
    r0, r1, r2 = a[..., 0, :], a[..., 1, :], a[..., 2, :]
    # columns of adj(a) are the cross products of the rows
    return jnp.stack([jnp.cross(r1, r2), jnp.cross(r2, r0), jnp.cross(r0, r1)], axis=-1)


def solve3(a: Array, b: Array) -> Array:
    """x with a x = b for a (..., 3, 3) and b (..., 3)."""
    adj = adjugate3(a)
    det = jnp.sum(a[..., 0, :] * adj[..., :, 0], axis=-1)
    return jnp.einsum("...ij,...j->...i", adj, b) / det[..., None]
