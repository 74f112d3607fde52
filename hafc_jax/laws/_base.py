"""The adaptive-law protocol: one object per law, in the manner of optax's transformations.

A law is a frozen, field-less dataclass (hashable: it is part of the static ``Structure``, the
jit cache key) whose methods are pure functions of explicit arguments:

- ``init(learning, n_basis, n_theta) -> state``: the law's own state (a NamedTuple of arrays)
  at t = 0;
- ``derivative(params, state, sig) -> state``: d state / dt from the loop's signals
  (``LawSignals``) and the run's numbers (``params.learning``, ``params.gains``);
- ``control(state, bases)``: its increment of the direct adaptive signal u_d (3,) (Eq. (10)),
  or None; ``revision(state, bases)``: its (dA1, dA2, dB) of the inversion model
  (Eqs. (11)-(13)), or None;
- ``weights(state)``: the weights the metrics report (``slot`` says which: ``"direct"`` is
  ``weight_norm_*``, ``final.W``, ``weights_direct_selected``; ``"model"`` the ``*_indirect``
  ones, ``final.Phi``); ``bounded(state)``: what the divergence check bounds by
  ``bound_weight`` (Frobenius norm of each);
- ``coupling(p) -> Coupling | None``: its ``(g, c)`` in the bounded linear analysis' per-axis
  form (``analysis/transition.py``), from the learning parameters, the PE levels ``alpha0``,
  ``alpha1``, ``gamma_pe`` and the gains ``kp``, ``ki`` in the mapping ``p``;
- class attributes: ``name`` (the config's word), ``fields`` (the run parameters the law
  brings, ``hafc_jax._fields.Field``), ``reads`` (every run parameter it reads),
  ``learning_rate`` (the one its root locus varies).

The laws that fill the direct slot (the paper's direct law and the modifications of it) derive
from ``DirectWeights``: sigma-pi weights W_d (n_basis, 3) from zero and u_d = W_d^T beta_d (10),
so that such a law writes only its ``derivative`` (and ``coupling``).

The loop holds a tuple of laws and their states and asks nothing else (closed_loop/_laws.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

from .._lazy import lazy

_direct = lazy("hafc_jax.control._direct")


class Bases(NamedTuple):
    """The regressors the laws' contributions read (one controller evaluation)."""

    beta_d: Any  # (46,) the sigma-pi basis (scaled, direct_basis_gain included)
    basis_values: tuple  # (beta_omega, beta_x, beta_delta) of the indirect basis
    x_scale: Any  # (3,) divisor of x inside Theta


class LawSignals(NamedTuple):
    """What a law's derivative may read at one evaluation of the loop."""

    bases: Bases
    ePb: Any  # (3,) e^T P b
    Theta: Any  # (n_theta,) indirect regressor (14), actual surfaces
    omega: Any  # (3,) measured rates (with noise)
    x: Any  # (3,) [dV, dalpha, dbeta]
    surf_dev: Any  # (3,) actual surfaces - trim
    omega_dot_hat: Any  # (3,) angular-acceleration estimate (ideal or filtered)
    nominal: tuple  # (A1*, A2*, B*) the inversion starts from


class Coupling(NamedTuple):
    """``g``: gain on ``b^T P e`` in the adaptive signal; ``c``: its self-damping (1/s)."""

    g: Any
    c: Any


@dataclass(frozen=True)
class Law:
    """Base of every law: no contribution, no coupling (override what the law has)."""

    name: ClassVar[str] = ""
    fields: ClassVar[tuple] = ()
    reads: ClassVar[tuple[str, ...]] = ()
    learning_rate: ClassVar[str | None] = None
    slot: ClassVar[str] = "direct"  # "direct" (W-like, (46, 3)) or "model" (Phi-like)

    def init(self, learning, n_basis: int, n_theta: int):
        raise NotImplementedError

    def derivative(self, params, state, sig: LawSignals):
        raise NotImplementedError

    def control(self, state, bases: Bases):
        return None

    def revision(self, state, bases: Bases):
        return None

    def weights(self, state):
        raise NotImplementedError

    def bounded(self, state) -> tuple:
        return (self.weights(state),)

    def coupling(self, p) -> Coupling | None:
        return None


@dataclass(frozen=True)
class DirectWeights(Law):
    """Base of the direct-slot laws: sigma-pi weights W_d (n_basis, 3), zero at t = 0
    (``control._direct.DirectState``), their increment u_d = W_d^T beta_d (10), reported and
    bounded as W; Gamma is the learning rate. A subclass writes ``derivative`` (returning a
    ``DirectState``) and ``coupling``."""

    learning_rate: ClassVar[str | None] = "gamma"
    slot: ClassVar[str] = "direct"

    def init(self, learning, n_basis, n_theta):
        return _direct.init(n_basis)

    def control(self, state, bases):
        return _direct.output(state, bases.beta_d)

    def weights(self, state):
        return state.W
