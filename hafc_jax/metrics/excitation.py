"""Persistent-excitation levels over the window ``pe_window_s`` (the analysis' inputs):
``pe_alpha0`` = window mean of beta_d' beta_d (30) and ``pe_alpha1`` = window mean of
Theta' Theta (62) (ODE quadratures; shared by the axes, reported per axis), ``pe_gamma`` = window
sup of |(e' P b)_i| per axis and ``pe_gamma_norm`` = window sup of ||e' P b|| (29) (at the step
times while ok)."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import control, jnp
from ._base import Metric, Observer


@dataclass(frozen=True)
class Excitation(Observer):
    name = "excitation"
    metrics = (
        Metric("pe_alpha0", "1", "Eq. (30): window mean of beta_d^T beta_d (persistent excitation)",
               True),
        Metric("pe_alpha1", "1", "Eq. (62): window mean of Theta^T Theta (persistent excitation)",
               True),
        Metric("pe_gamma", "1", "Eq. (29): window sup of |(e^T P b)_i| per axis", True),
        Metric("pe_gamma_norm", "1", "Eq. (29): window sup of ||e^T P b|| over the axes"),
    )  # fmt: skip

    def ode_init(self):
        z = jnp.zeros(())
        return z, z  # int over the window of beta_d' beta_d, of Theta' Theta

    def ode_derivative(self, state, stage):
        w = stage.in_window
        return w * jnp.sum(stage.beta_d**2), w * jnp.sum(stage.Theta**2)

    def init(self):
        z = jnp.zeros(())
        return jnp.zeros(3), z, z  # sup |ePb_i|, sup ||ePb||, steps in the window

    def observe(self, acc, step):
        sup, norm_sup, steps = acc
        ok = step.was_ok
        win = ok & (step.in_window > 0)
        ePb = step.sig.ePb
        return (
            jnp.where(win, jnp.maximum(sup, jnp.abs(ePb)), sup),
            jnp.where(win, jnp.maximum(norm_sup, control.safe_norm(ePb)), norm_sup),
            steps + jnp.where(ok, step.in_window, 0.0),
        )

    def finalize(self, end):
        beta, theta = end.ode[self.name]
        sup, norm_sup, steps = end.acc[self.name]
        window = jnp.maximum(steps * end.dt, end.dt)
        return jnp.full(3, beta / window), jnp.full(3, theta / window), sup, norm_sup


OBSERVER = Excitation()
