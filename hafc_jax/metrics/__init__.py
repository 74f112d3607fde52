"""Metrics as observers (``_base.Observer``): each family of per-run metrics one object with its
states, its observation at the step times and its finalisation; ``registry.METRICS`` by name
with units and long names (what the results files label their datasets with), and the saved
history's outputs (``history.HISTORY``)."""

from ._base import End as End
from ._base import Metric as Metric
from ._base import Observer as Observer
from ._base import Stage as Stage
from ._base import Step as Step
from .history import HISTORY as HISTORY
from .history import Output as Output
from .history import Sample as Sample
from .registry import METRICS as METRICS
from .registry import OBSERVERS as OBSERVERS
