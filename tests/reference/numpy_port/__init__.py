"""The independent NumPy port of the closed loop, one port with a plant switch (issue 17 item 8):
the reference the tests check the engine against (tests/test_benchmark_gtm_port.py,
tests/test_benchmark_baseline.py) and the NumPy baseline the throughput benchmarks time
(benchmarks/gtm_throughput.py, benchmarks/sweep_throughput.py).

``port_model(config)`` builds the port's numbers for the config's plant and
``simulate_single`` / ``simulate_vectorised(config, model, params)`` run them; the plant is the
config's ``plant``:

- ``"gtm"``: ``gtm.py``, the nonlinear GTM T2 (NASA's aero build-up, 6-DOF rigid body, engine)
  with the direct law and RLS, every metric of the engine;
- ``"linear"``: ``linear.py``, the linear rate plant with the direct law, the linear benchmark's
  speed baseline (specialised: the fixed inversion's gain computed once).

What the plants share is ``_common.py`` (the status codes, the RK4 tableau, the Lyapunov P of
Eq. (16), the refusal ``UnsupportedConfig``). Each plant module writes its own loop: the GTM's
carries the indirect law and the revised model, the linear one only what its benchmark times
(what each implements, and refuses, is in its docstring). Written from the package's
documented equations, not from its code paths; only numbers come from the package.
"""

from __future__ import annotations

from . import gtm, linear
from ._common import STATUS_DIVERGED, STATUS_NONFINITE, UnsupportedConfig

PLANTS = {"gtm": gtm, "linear": linear}

__all__ = [
    "PLANTS", "STATUS_DIVERGED", "STATUS_NONFINITE", "UnsupportedConfig", "check_supported",
    "plant_of", "port_model", "simulate_single", "simulate_vectorised",
]  # fmt: skip


def plant_of(config):
    """The port's module for the config's plant (UnsupportedConfig for a plant it lacks)."""
    try:
        return PLANTS[config.plant]
    except KeyError:
        raise UnsupportedConfig(
            f"the NumPy port has no plant {config.plant!r} (it has {', '.join(PLANTS)})"
        ) from None


def check_supported(config) -> None:
    plant_of(config).check_supported(config)


def port_model(config):
    """Every number of the config's closed loop, host-side (NumPy float64)."""
    return plant_of(config).port_model(config)


def simulate_single(config, model, params) -> dict:
    """One run (arrays without a batch axis; a Python loop over the steps)."""
    return plant_of(config).simulate_single(config, model, params)


def simulate_vectorised(config, model, params) -> dict:
    """The same step on a leading batch axis (a Python loop over the steps only)."""
    return plant_of(config).simulate_vectorised(config, model, params)
