"""The adaptive coupling ``(g, c)`` of any combination of laws, from the laws' own ``coupling``.

Each law object (``hafc_jax/laws``) says what it adds to the per-axis form of
``transition.py``: a gain ``g`` on ``b^T P e`` in the adaptive signal ``w`` and a self-damping
``c``; a combination's coupling is their sum (the laws' terms add in ``w``'s equation). A
combination has an analysis when exactly one of its laws has a learning rate (one adaptive
signal per axis; others may only damp it, as RLS does in (72)): the direct law (31), the
Lyapunov indirect law (61), direct + RLS (72), and the laws beyond the paper.

A law combination is named by its registry names (a tuple) or by the paper's name of its
section III case (``"direct"``, ``"indirect"``, ``"hybrid_rls"``, ``PAPER_CASES``), under which
the paper's approximations (``approximations.REGIMES``) and printed loops are filed.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp

from ..laws import LAWS, Coupling

# the paper's section III cases and the laws each runs (data: the loop never reads it)
PAPER_CASES = {"direct": ("direct",), "indirect": ("lyapunov",), "hybrid_rls": ("direct", "rls")}
# what a case's equations fix: (72) is the direct law with mu = 0
PAPER_PINS = {"hybrid_rls": {"mu": 0.0}}


def law_names(law) -> tuple[str, ...]:
    """The registry names of ``law`` (a paper case name or a tuple of law names)."""
    if isinstance(law, str):
        if law in PAPER_CASES:
            return PAPER_CASES[law]
        return (law,) if law in LAWS else _unknown(law)
    return tuple(law)


def _unknown(law):
    known = (*PAPER_CASES, *LAWS)
    raise ValueError(f"unknown law {law!r}; expected one of {known} or a tuple of law names")


def case_of(names) -> str | tuple[str, ...]:
    """The paper's case name of the law names ``names`` where one matches (its approximations
    and printed loops apply), else the tuple itself; ValueError where there is no analysis."""
    names = tuple(names)
    for n in names:
        if n not in LAWS:
            _unknown(n)
    rates = [n for n in names if LAWS[n].learning_rate is not None]
    if len(rates) != 1:
        raise ValueError(
            f"no bounded linear analysis for the laws {list(names)}: exactly one of them must"
            " have a learning rate (one adaptive signal per axis)"
        )
    for case, members in PAPER_CASES.items():
        if sorted(members) == sorted(names):
            return case
    return names


def learning_rate_of(law) -> str:
    """The run parameter a combination's root locus varies (its one law with a rate)."""
    return next(LAWS[n].learning_rate for n in law_names(law) if LAWS[n].learning_rate)


def coupling_of(law, p) -> Coupling:
    """``(g, c)``: the sum of the laws' couplings from ``p`` (the learning parameters by run
    parameter name, ``alpha0``, ``alpha1``, ``gamma_pe``, ``kp``, ``ki``; broadcast). A paper
    case applies what its equations fix (``PAPER_PINS``)."""
    if isinstance(law, str) and law in PAPER_PINS:
        p = {**p, **PAPER_PINS[law]}
    parts = [LAWS[n].coupling(p) for n in law_names(law)]
    parts = [c for c in parts if c is not None]
    g = functools.reduce(lambda a, b: a + b, (c.g for c in parts))
    c = functools.reduce(lambda a, b: a + b, (c.c for c in parts))
    return Coupling(*jnp.broadcast_arrays(jnp.asarray(g), jnp.asarray(c)))
