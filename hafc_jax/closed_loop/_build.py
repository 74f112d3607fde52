"""The plant and the controller's model of a config's own flight condition, eagerly (host side).

``build(config)`` trims and linearises at the config's condition (cached per condition) and
raises ``BuildError`` (one line) where that condition does not trim; ``check_trim(config)`` is
that check alone, the one a command makes before it starts work. Inside a batch a failed trim
is a per-run status instead.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from ._config import ConfigError, SimConfig
from ._numbers import ControllerModel, aircraft_tables, condition_numbers, plant_and_model
from ._structure import structure


class BuildError(ConfigError):
    """The plant or the controller's model cannot be built for a config (a trim that does not
    converge at its flight condition): one line. A ConfigError, hence a ValueError."""


class Built(NamedTuple):
    plant: Any  # static Plant object
    plant_params: Any  # pytree
    model: ControllerModel


def check_trim(config: SimConfig):
    """The condition numbers of ``config``'s own condition (one run's, NumPy leaves: trims and
    linear models through their caches), or ``BuildError`` where it does not trim: the check a
    command makes before it starts work, without building the plant's pytree (whose eager
    operations compile a dozen small programs in every process)."""
    import jax

    cn = condition_numbers(structure(config), config.eas_kt, config.altitude_ft,
                           config.damage_case)  # fmt: skip
    cn = jax.tree_util.tree_map(lambda x: x[0], cn)
    if not bool(cn.converged):
        raise BuildError(
            f"GTM trim did not converge at {config.eas_kt} kt EAS, {config.altitude_ft} ft,"
            f" damage case {config.damage_case}"
        )
    return cn


def build(config: SimConfig) -> Built:
    """Plant object, its params and the controller model at ``config``'s own condition."""
    from ._simulate import plant_of

    s = structure(config)
    cn = check_trim(config)
    pp, model = plant_and_model(
        s, cn, config.damage_case, config.damage_onset_s, aircraft_tables(s)
    )
    return Built(plant_of(s), pp, model)
