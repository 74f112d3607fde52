"""The adaptive laws as one part of the loop: the weights' derivatives at one evaluation.

Direct law (15) on W_d; Lyapunov indirect law (17)-(18) or RLS (22)-(24) on Phi (and R); the
rate-derivative filter that RLS may use as its angular-acceleration estimate. The laws use the
actual surfaces, so there is no algebraic loop with the controller's output.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from .. import control
from ..control import _direct as direct
from ..control import _indirect_lyapunov as ilyap
from ..control import _rls as rls
from ._controller import Output
from ._params import Params
from ._structure import Structure


class LawDerivatives(NamedTuple):
    W: Array
    Phi: Array
    R: Array
    accel_z: Array


def init_weights(structure: Structure, params: Params) -> tuple[Array, Array, Array]:
    """(W_d, Phi, R) at t = 0: zero weights, R(0) = r I for RLS (else an empty (0, 0))."""
    n_theta = structure.n_theta
    R = (
        rls.init(rls.RLSParams(r=params.learning.r), n_theta).R
        if structure.indirect == "rls"
        else jnp.zeros((0, 0))
    )
    return direct.init(control.N_SIGMA_PI).W, jnp.zeros((n_theta, 3)), R


def derivatives(
    structure: Structure,
    params: Params,
    out: Output,
    Theta: Array,
    W: Array,
    Phi: Array,
    R: Array,
    accel_z: Array,
    omega: Array,
    x: Array,
    surf_dev: Array,
    omega_dot_true: Array,
) -> LawDerivatives:
    """d/dt of the weights, the RLS covariance and the derivative-filter state."""
    lr = params.learning
    if structure.direct:
        dW = direct.derivative(
            direct.DirectParams(lr.gamma, lr.mu), direct.DirectState(W), out.beta_d, out.ePb
        ).W
    else:
        dW = jnp.zeros_like(W)
    dR = jnp.zeros_like(R)
    d_accel_z = jnp.zeros(3)
    tau_f = params.actuation.accel_filter_tau_s
    if structure.indirect == "lyapunov":
        dPhi = ilyap.derivative(
            ilyap.LyapunovIndirectParams(lr.lam, lr.eta, lr.r),
            ilyap.LyapunovIndirectState(Phi),
            Theta,
            out.ePb,
        ).Phi
    elif structure.indirect == "rls":
        if structure.accel_estimate == "ideal":
            omega_dot_hat = omega_dot_true
        else:
            omega_dot_hat, d_accel_z = control.acceleration.filter_estimate(tau_f, accel_z, omega)
        # eps_hat (24) against the nominal model (not the revised one)
        A1s, A2s, Bs = out.nominal
        eps_hat = rls.modelling_error(omega_dot_hat, A1s, A2s, Bs, omega, x, surf_dev)
        d = rls.derivative(rls.RLSState(Phi, R), Theta, eps_hat)
        dPhi, dR = d.Phi, 0.5 * (d.R + d.R.T)
    else:
        dPhi = jnp.zeros_like(Phi)
    if structure.accel_estimate == "filter" and structure.indirect != "rls":
        _, d_accel_z = control.acceleration.filter_estimate(tau_f, accel_z, omega)
    return LawDerivatives(W=dW, Phi=dPhi, R=dR, accel_z=d_accel_z)
