"""The laws' lazily imported modules (``hafc_jax._lazy``)."""

from .._lazy import control as control
from .._lazy import jnp as jnp
from .._lazy import lazy as lazy
