"""High-frequency content: ``hf_fraction`` = int y_q^2 / int omega_e,q^2, with y_q the pitch-rate
error through the first-order high-pass s / (s + w_c), w_c = hf_cutoff_factor * a_q;
``hf_fraction_elevator`` the same for delta_e - delta_e,trim. The filters and the two integrals
are ODE states; the denominators are the tracking observer's ISE and the effort observer's
elevator energy (read by name at the end)."""

from __future__ import annotations

from dataclasses import dataclass

from .._lazy import jnp
from ._base import Metric, Observer


def safe_ratio(num, den):
    """num / den, 0 where den is 0."""
    return jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), 0.0)


@dataclass(frozen=True)
class HighFrequency(Observer):
    name = "high_frequency"
    metrics = (
        Metric("hf_fraction", "1", "fraction of the pitch-rate error's energy above the HF cutoff"),
        Metric("hf_fraction_elevator", "1",
               "fraction of the elevator deviation's energy above HF cutoff"),
    )  # fmt: skip

    def ode_init(self):
        z = jnp.zeros(())
        return jnp.zeros(2), z, z  # high-pass states [q error, elevator], int y_q^2, int y_e^2

    def ode_derivative(self, state, stage):
        hp = state[0]
        y_q = stage.omega_e[1] - hp[0]
        y_e = stage.surf_dev[1] - hp[1]
        return stage.hf_cutoff * jnp.stack([y_q, y_e]), y_q**2, y_e**2

    def finalize(self, end):
        _, hf_q, hf_e = end.ode[self.name]
        ise, energy_e = end.ode["tracking"], end.ode["effort"]
        return safe_ratio(hf_q, ise[1]), safe_ratio(hf_e, energy_e)


OBSERVER = HighFrequency()
