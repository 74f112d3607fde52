"""Classical RK4 over the whole loop, its four stages as one scan (one traced vector field).

The integrator knows nothing of the loop: it steps any ``f(z, t, first) -> (dz, signals)``
over a pytree state and returns the signals of the first stage (at t_k), which is what the
observers and the history read, and the first stage's derivative (for the sampled controller's
forward-Euler states).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ._batching import batched_like

tmap = jax.tree_util.tree_map

# stage nodes c_i, weights w_i and the first-stage flag (the scan's xs)
_C = np.array([0.0, 0.5, 0.5, 1.0])
_W = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0
_FIRST = np.array([1, 0, 0, 0], dtype=np.int32)


def axpy(z, a, dz):
    return tmap(lambda u, v: u + a * v, z, dz)


def rk4_increment(f, z, t, dt: float, signals0, extra0):
    """(sum_i w_i k_i, k_1, signals at stage 1) for one step of ``f``.

    ``f(z, t, extra, first) -> (dz, signals, extra_out)``: ``extra`` carries a value that the
    first stage sets and the later stages read (the command at t_k, for the delay line)."""

    def stage(carry, cw):
        k_prev, incr, k1, s1, extra = carry
        ci, wi, is_first = cw
        first = is_first > 0
        k, s, extra_out = f(axpy(z, ci * dt, k_prev), t + ci * dt, extra, first)
        k1 = tmap(lambda a, b: jnp.where(first, a, b), k, k1)
        s1 = tmap(lambda a, b: jnp.where(first, a, b), s, s1)
        extra = jnp.where(first, extra_out, extra)
        return (k, axpy(incr, wi, k), k1, s1, extra), None

    zero = tmap(jnp.zeros_like, z)
    # batched from the start where z is (one batching pass of the stage scan under vmap)
    init = batched_like((zero, zero, zero, signals0, extra0), z)
    (_, incr, k1, s1, _), _ = jax.lax.scan(stage, init, (_C, _W, _FIRST))
    return incr, k1, s1
