"""Weight norms per law slot (``Law.slot``): ``weight_norm_peak``/``_final`` of the direct slot
(||W_d||_F), ``weight_norm_peak_indirect``/``_final_indirect`` of the model slot (||Phi||_F);
the peaks over the step times while ok and the end."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import control, jnp
from ._base import Metric, Observer


@dataclass(frozen=True)
class Weights(Observer):
    name = "weights"
    metrics = (
        Metric("weight_norm_peak", "1", "largest Frobenius norm of the direct law's weights"),
        Metric("weight_norm_final", "1", "Frobenius norm of the direct law's weights at the end"),
        Metric("weight_norm_peak_indirect", "1",
               "largest Frobenius norm of the indirect law's weights"),
        Metric("weight_norm_final_indirect", "1",
               "Frobenius norm of the indirect law's weights at the end"),
    )  # fmt: skip

    def init(self):
        z = jnp.zeros(())
        return z, z

    def observe(self, acc, step):
        wd, phi = acc
        ok = step.was_ok
        return (
            jnp.where(ok, jnp.maximum(wd, control.safe_norm(step.W)), wd),
            jnp.where(ok, jnp.maximum(phi, control.safe_norm(step.Phi)), phi),
        )

    def finalize(self, end):
        wd, phi = end.acc[self.name]
        w, p = control.safe_norm(end.W), control.safe_norm(end.Phi)
        return jnp.maximum(wd, w), w, jnp.maximum(phi, p), p


OBSERVER = Weights()
