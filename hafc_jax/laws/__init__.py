"""Adaptive laws as objects (``_base.Law``): the paper's direct (15), Lyapunov indirect
(17)-(18) and RLS (22)-(24) laws, and those beyond the paper; ``registry.LAWS`` by name."""

from ._base import Bases as Bases
from ._base import Coupling as Coupling
from ._base import DirectWeights as DirectWeights
from ._base import Law as Law
from ._base import LawSignals as LawSignals
from .registry import LAW_FIELDS as LAW_FIELDS
from .registry import LAWS as LAWS
from .registry import law as law
