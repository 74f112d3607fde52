"""Basis functions: the sigma-pi basis beta_d of the direct law and the indirect regressor Theta.

Scaling (docs/controller.md): every entry is O(1) or smaller at trim so that the learning rates
of the paper's decades act on comparable signals: rho V^2 is divided by its trim value
(qbar_n = rho V^2 / (rho0 V0^2) = 1 at trim), angles are in rad, rates in rad/s, u, v, w are
divided by V0, the throttle is a fraction (percent / 100).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple, Protocol

import jax.numpy as jnp
from jax import Array

N_SIGMA_PI = 46


class BasisScales(NamedTuple):
    """Normalisation constants of the basis (trim values)."""

    rho_v2_trim: Array  # rho0 * V0^2 at trim (slug/ft^3 * ft^2/s^2)
    speed_trim: Array  # V0, ft/s


class FlightState(Protocol):
    """What the basis reads of the measured flight state (``plant.Measurement`` has it):
    angles in rad, ``rho`` slug/ft^3, ``V`` ft/s, ``uvw`` (3,) ft/s, throttle a fraction."""

    alpha: Array
    beta: Array
    rho: Array
    V: Array
    uvw: Array
    theta: Array
    phi: Array
    throttle: Array


def sigma_pi_basis(scales: BasisScales, meas: FlightState, omega: Array, surfaces: Array) -> Array:
    """beta_d = [C1 .. C6] (46,) of section II from the measured flight state ``meas``
    (``FlightState``), the rates the controller uses ``omega`` (3,) (the measured ones with the
    gyro noise) and the surfaces (3,) rad absolute.

    C1 = qn [1 a b a^2 b^2 ab] (6); C2 = qn omega (x) [1 a b] (9); C3 = qn delta (x) [1 a b] (9);
    C4 = omega (x) omega (9); C5 = omega (x) [u v w]/V0 (9); C6 = [1 theta phi throttle] (4).
    """
    alpha, beta, rho, speed, uvw = meas.alpha, meas.beta, meas.rho, meas.V, meas.uvw
    theta, phi, throttle = meas.theta, meas.phi, meas.throttle
    qn = rho * speed**2 / scales.rho_v2_trim
    one_ab = jnp.stack([jnp.ones_like(alpha), alpha, beta])
    c1 = qn * jnp.stack([1.0, alpha, beta, alpha**2, beta**2, alpha * beta])
    c2 = qn * jnp.kron(omega, one_ab)
    c3 = qn * jnp.kron(surfaces, one_ab)
    c4 = jnp.kron(omega, omega)
    c5 = jnp.kron(omega, uvw / scales.speed_trim)
    c6 = jnp.stack([1.0, theta, phi, throttle])
    return jnp.concatenate([c1, c2, c3, c4, c5, c6])


def sigma_pi_index(term: str, axis_or_surface: int) -> int:
    """Index in beta_d of the linear element of C2 ('omega') or C3 ('delta'), e.g. W_{q,q}."""
    base = {"omega": 6, "delta": 15}[term]
    return base + 3 * axis_or_surface


# --- indirect regressor -----------------------------------------------------------------


@dataclass(frozen=True)
class IndirectBasis:
    """The basis of the indirect regressor Theta (Eq. 14): a static, hashable object (a frozen
    dataclass without fields: equal to every instance of its class, ``ReducedBasis()`` as its
    repr, which keys the stored programs) that knows its sizes and its own named indices. ``k``
    terms per rate and surface, ``kx`` per state.

    Theta = [omega (x) beta_omega, (x / x_scale) (x) beta_x, delta (x) beta_delta], so the row of
    Phi that multiplies rate/state/surface ``j`` times basis term ``l`` is ``block + j k + l``.
    """

    name: ClassVar[str] = ""
    k: ClassVar[int] = 1
    kx: ClassVar[int] = 1

    @property
    def size(self) -> int:
        """Length of Theta: 3 k + 3 kx + 3 k."""
        return 3 * self.k + 3 * self.kx + 3 * self.k

    def index(self, block: str, j: int, term: int = 0) -> int:
        """Row of Phi for ``block`` in ('omega', 'x', 'delta'), component ``j``, basis ``term``.

        With the reduced basis, Phi[index('omega', j), i] is dA1_hat[i, j] (likewise dA2, dB)."""
        if block == "omega":
            return j * self.k + term
        if block == "x":
            return 3 * self.k + j * self.kx + term
        if block == "delta":
            return 3 * self.k + 3 * self.kx + j * self.k + term
        raise ValueError(f"unknown regressor block {block!r} (omega, x, delta)")

    def values(self, scales: BasisScales, alpha, beta, rho, speed):
        """(beta_omega (k,), beta_x (kx,), beta_delta (k,))."""
        raise NotImplementedError

    def x_scale(self, scales: BasisScales) -> Array:
        """Divisor of x = [dV, da, db] inside Theta."""
        raise NotImplementedError


class ReducedBasis(IndirectBasis):
    """All ones (k = kx = 1), so Phi^T = [dA1_hat, dA2_hat, dB_hat] exactly; x unscaled."""

    name = "reduced"
    k = 1
    kx = 1

    def values(self, scales, alpha, beta, rho, speed):
        one = jnp.ones((1,))
        return one, one, one

    def x_scale(self, scales):
        return jnp.ones(3)


class GTMBasis(IndirectBasis):
    """The paper's beta_omega = qn [1 a b], beta_x = qn, beta_delta = beta_omega; x scaled by
    [V0, 1, 1] so that every regressor entry is O(1) or smaller."""

    name = "gtm"
    k = 3
    kx = 1

    def values(self, scales, alpha, beta, rho, speed):
        qn = rho * speed**2 / scales.rho_v2_trim
        bw = qn * jnp.stack([jnp.ones_like(alpha), alpha, beta])
        return bw, qn[None], bw

    def x_scale(self, scales):
        return jnp.stack([scales.speed_trim, 1.0, 1.0])


INDIRECT_BASES = {b.name: b for b in (ReducedBasis(), GTMBasis())}


def indirect_basis(kind: str) -> IndirectBasis:
    """The basis object named ``kind`` ('reduced' or 'gtm')."""
    try:
        return INDIRECT_BASES[kind]
    except KeyError:
        raise ValueError(f"unknown indirect basis {kind!r}") from None


def indirect_basis_values(kind: str, scales: BasisScales, alpha, beta, rho, speed):
    """(beta_omega (k,), beta_x (kx,), beta_delta (k,)) for the basis named ``kind``."""
    return indirect_basis(kind).values(scales, alpha, beta, rho, speed)


def indirect_x_scale(kind: str, scales: BasisScales) -> Array:
    """Divisor of x = [dV, da, db] inside Theta for the basis named ``kind``."""
    return indirect_basis(kind).x_scale(scales)


def indirect_size(kind: str) -> int:
    """Length of Theta for the basis named ``kind``."""
    return indirect_basis(kind).size


def indirect_regressor(basis_values, x_scale, omega, x, surfaces_dev) -> Array:
    """Theta = [omega (x) beta_omega, (x / x_scale) (x) beta_x, delta (x) beta_delta] (Eq. 14).

    The paper prints Theta^T = [omega^T beta_omega^T, x^T beta_x^T, delta^T beta_delta^T];
    read as a Kronecker product it gives every rate, state and surface its own weights on each
    basis term (docs/errata.md).
    """
    bw, bx, bd = basis_values
    return jnp.concatenate(
        [jnp.kron(omega, bw), jnp.kron(x / x_scale, bx), jnp.kron(surfaces_dev, bd)]
    )


def revised_model_increments(Phi: Array, basis_values, x_scale) -> tuple[Array, Array, Array]:
    """(dA1_hat, dA2_hat, dB_hat) (3, 3) each from Phi (n_theta, 3), Eqs. (11)-(13).

    Phi^T Theta = dA1_hat omega + dA2_hat x + dB_hat delta by construction.
    """
    bw, bx, bd = basis_values
    kw, kx, kd = bw.shape[0], bx.shape[0], bd.shape[0]
    pw = Phi[: 3 * kw].reshape(3, kw, 3)
    px = Phi[3 * kw : 3 * kw + 3 * kx].reshape(3, kx, 3)
    pd = Phi[3 * kw + 3 * kx :].reshape(3, kd, 3)
    dA1 = jnp.einsum("jli,l->ij", pw, bw)
    dA2 = jnp.einsum("jli,l->ij", px, bx) / x_scale[None, :]
    dB = jnp.einsum("jli,l->ij", pd, bd)
    return dA1, dA2, dB
