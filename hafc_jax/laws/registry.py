"""The adaptive laws by name: one line per law (a config's ``laws = [...]`` names them).

Adding a law is one new file in this folder and one line here (docs/design.md, "How to add a
law"). Importing this module imports no JAX (the laws import theirs on first use).
"""

from __future__ import annotations

import importlib

# the modules of this folder that hold a law (each defines ``LAW``), one line per law
_MODULES = (
    "direct",  # the paper's direct law (15), e-modification
    "lyapunov",  # the paper's normalised Lyapunov indirect law (17)-(18)
    "rls",  # the paper's recursive least squares (22)-(24)
    "sigma",  # the sigma-modification (Ioannou)
    "ocm",  # the optimal control modification (Nguyen)
    "deadzone",  # the continuous dead zone (Slotine & Coetsee; Ioannou & Sun)
)

LAWS = {
    law.name: law for law in (importlib.import_module(f"{__package__}.{m}").LAW for m in _MODULES)
}

# the run parameters the laws bring beyond the paper's (gamma, mu, lam, eta, r), in law order
LAW_FIELDS = tuple(f for law in LAWS.values() for f in law.fields)


def law(name: str):
    """The law object named ``name``."""
    try:
        return LAWS[name]
    except KeyError:
        raise ValueError(f"unknown adaptive law {name!r} (known: {', '.join(LAWS)})") from None
