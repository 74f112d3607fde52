"""The adaptive laws as one part of the loop: a tuple of law objects and their states.

Everything here goes through the law protocol (``hafc_jax/laws/_base.py``): the states at
t = 0, their derivatives, the laws' contributions to the direct signal and to the inversion
model, the weights the metrics report per slot, and what the divergence check bounds. Nothing
asks for a law's name. The laws use the actual surfaces, so there is no algebraic loop with the
controller's output.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
from jax import Array

from .. import control
from ..laws import Bases, LawSignals
from ._params import Params
from ._structure import Structure


def init_states(structure: Structure, params: Params) -> tuple:
    """Every law's state at t = 0, in the order of ``structure.laws``."""
    n_theta = structure.n_theta
    return tuple(law.init(params.learning, control.N_SIGMA_PI, n_theta) for law in structure.laws)


def derivatives(structure: Structure, params: Params, states: tuple, sig: LawSignals) -> tuple:
    """d/dt of every law's state."""
    return tuple(
        law.derivative(params, st, sig) for law, st in zip(structure.laws, states, strict=True)
    )


def _add(a, b):
    if isinstance(a, tuple):  # a model revision (dA1, dA2, dB)
        return tuple(x + y for x, y in zip(a, b, strict=True))
    return a + b


def _total(parts: list):
    """The sum of the laws' contributions (the first one itself when there is one: a single
    law's numbers are its own bytes), or None when no law contributes."""
    return functools.reduce(_add, parts) if parts else None


def direct_signal(structure: Structure, states: tuple, bases: Bases) -> Array:
    """u_d (3,): the sum of the laws' direct increments (zero when none has one)."""
    parts = [law.control(st, bases) for law, st in zip(structure.laws, states, strict=True)]
    total = _total([p for p in parts if p is not None])
    return jnp.zeros(3) if total is None else total


def model_revision(structure: Structure, states: tuple, bases: Bases):
    """(dA1, dA2, dB) summed over the laws that revise the inversion model, or None."""
    parts = [law.revision(st, bases) for law, st in zip(structure.laws, states, strict=True)]
    return _total([p for p in parts if p is not None])


def slot_weights(structure: Structure, states: tuple, slot: str) -> Array:
    """The weights reported in ``slot`` ("direct": (46, 3), "model": (n_theta, 3)): the sum over
    the laws of that slot, zeros when there is none."""
    parts = [
        law.weights(st) for law, st in zip(structure.laws, states, strict=True) if law.slot == slot
    ]
    total = _total(parts)
    if total is not None:
        return total
    rows = control.N_SIGMA_PI if slot == "direct" else structure.n_theta
    return jnp.zeros((rows, 3))


def bounded(structure: Structure, states: tuple) -> list[Array]:
    """Every array the divergence check bounds by ``bound_weight`` (its Frobenius norm)."""
    return [a for law, st in zip(structure.laws, states, strict=True) for a in law.bounded(st)]
