"""Host values to JAX arrays without a compiled program.

``jnp.asarray`` of a NumPy array or Python scalar runs a small XLA program the first time a
shape and dtype are met (its "stage" or ``convert_element_type``), compiled afresh in every
process: 5-30 ms each, tens of them in a command's set-up (issue 19 item 5: the fixed cost of a
``hafc tune`` call). ``jax.device_put`` of the same values, converted by NumPy, is one transfer
and gives the same array: the same values (a cast of a concrete value is exact or rounds the
same way in NumPy), the same dtype, not weakly typed, on the default device, uncommitted.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def device_array(x, dtype=None):
    """``jnp.asarray(x, dtype)`` for a concrete ``x`` (NumPy, a Python value or a JAX array) by
    one transfer; a tracer goes to ``jnp.asarray`` (under a trace there is nothing to save).
    A Python scalar without ``dtype`` is the one case with another result: ``jnp.asarray`` makes
    it weakly typed, this does not; callers give the dtype."""
    if isinstance(x, jax.core.Tracer):
        return jnp.asarray(x, dtype)
    return jax.device_put(np.asarray(x, dtype))
