"""The static structure of a closed loop: the only input that keys the jit cache.

It holds what fixes shapes or code paths, and nothing else: which plant, which laws, which
basis, how the loop is integrated and for how many steps, what is recorded. Two configs that
differ only in numbers (a learning rate, a gain, the flight condition, a bound) have equal
structures, so they share one compiled function (tests/test_closed_loop_structure.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..control import IndirectBasis, indirect_basis
from ..laws import law
from ._config import SimConfig


@dataclass(frozen=True)
class Structure:
    plant: str  # "linear" | "gtm"
    linear_model: str  # "gtm" (the GTM's own linearisation) | "nasa_synthetic"
    inversion_model: str  # "nominal" | "true" (linear plant only: tests)
    laws: tuple  # the adaptive-law objects (hafc_jax/laws), in the config's order
    basis: IndirectBasis
    controller: str  # "continuous" | "sampled"
    actuator: str  # "first_order" | "ideal"
    accel_estimate: str  # "ideal" | "filter"
    turbulence: str  # "none" | "dryden" (gust filter states in the loop)
    command: str  # "doublet" | "multisine"
    n_multisine: int  # number of multisine frequencies (a shape)
    dt: float  # the step: sets the scan length with the horizon, and the delay grid
    n_steps: int
    save_every: int
    delay_buffer_len: int  # steps of command history kept for the transport delay
    checkpoint: bool  # jax.checkpoint around the step (reverse-mode memory)

    @property
    def n_saved(self) -> int:
        return -(-self.n_steps // self.save_every)

    @property
    def law_names(self) -> tuple[str, ...]:
        return tuple(law.name for law in self.laws)

    @property
    def n_theta(self) -> int:
        return self.basis.size


def structure(config: SimConfig) -> Structure:
    """The static part of ``config``."""
    return Structure(
        plant=config.plant,
        linear_model=config.linear_model,
        inversion_model=config.inversion_model,
        laws=tuple(law(name) for name in config.law_names),
        basis=indirect_basis(config.basis),
        controller=config.controller,
        actuator=config.actuator,
        accel_estimate=config.accel_estimate,
        turbulence=config.turbulence,
        command=config.command,
        n_multisine=len(config.multisine_freqs_hz),
        dt=config.dt,
        n_steps=config.n_steps,
        save_every=config.save_every,
        delay_buffer_len=config.delay_buffer_len,
        checkpoint=config.checkpoint,
    )


# the config keys that decide the structure (docs/design.md lists them; every other key is a
# number and never recompiles)
STRUCTURE_KEYS = (
    "plant", "linear_model", "inversion_model", "laws", "direct", "indirect", "indirect_basis",
    "controller", "actuator", "accel_estimate", "turbulence", "command",
    "multisine_freqs_hz" + " (its length)",
    "dt", "duration_s", "save_every", "delay_max_s", "checkpoint",
)  # fmt: skip
