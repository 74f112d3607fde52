"""Truth models the controller flies: the nonlinear GTM, the linear rate plant of eq. (1), and
the linear GTM with a loss of control effectiveness (``effectiveness.py``).

``PLANTS`` names them (the config's ``plant`` key); a new plant is a module here with a class
that follows ``base.Plant`` and one line in ``PLANTS`` (docs/design.md).
"""

from .base import Measurement as Measurement
from .base import Plant as Plant
from .effectiveness import EffectivenessPlant as EffectivenessPlant
from .gtm import GTMPlant as GTMPlant
from .linear import LinearPlant as LinearPlant

PLANTS = {"linear": LinearPlant, "gtm": GTMPlant, "effectiveness": EffectivenessPlant}
