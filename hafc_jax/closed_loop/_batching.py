"""Scan carries batched from the start under ``vmap``.

``lax.scan``'s batching rule finds which carries are batched by a fixed point: it batches the
body with the batched-ness of the initial carry, and where the body's output carry is batched
where its input was not, batches the whole body again. A carry that starts as a constant (the
RK4 stages' zeros, a run's status and accumulators) but becomes per-row after one step costs a
second pass, and every pass of an outer scan batches the scans inside it anew: the closed loop's
three nested scans (blocks, steps, RK4 stages) were batched 15 times on the GTM (13 on the linear
plant), most of its trace (2.7-3.0 s of the GTM batch program's, now 0.6 s; docs/benchmarks.md,
"Start-up"). ``batched_like(tree, ref)`` returns ``tree``'s values, batched wherever ``ref``'s
first leaf is, so that the fixed point holds at the first pass (where that leaf is not batched
and others are, the fixed point takes its passes as before: the same program, traced slower).
Outside ``vmap`` it is the identity (a ``select`` of one value on both sides, which XLA
removes).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

tmap = jax.tree_util.tree_map


def batched_like(tree, ref):
    """``tree`` (its values exactly), batched under ``vmap`` where ``ref``'s first leaf is."""
    leaves = [x for x in jax.tree_util.tree_leaves(ref) if jnp.size(x)]
    if not leaves:
        return tree
    first = jnp.ravel(leaves[0])[0]
    flag = first == first  # the value is irrelevant: both sides of the select are the same
    return tmap(lambda x: jnp.where(flag, x, x), tree)
