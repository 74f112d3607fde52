"""Learning-rate design (issue 9): objectives from the metrics, cached gradients, the tuner.

- ``objective``: ``Objective`` (per-axis weighted ISE, control effort, HF, divergence seen by a
  gradient) and the traced quantities a tuner constrains (predicted delay/phase margin, HF);
- ``gradient``: ``evaluate`` -- the values and the Jacobian in log or linear coordinates of any
  chosen run parameters, single or batched, one cached jitted function per structure; forward
  mode for few parameters, reverse mode with checkpointing for many (docs/tuning.md);
- ``spec`` / ``tuner``: the ``[tune]`` spec and ``tune`` (optax, bounds, augmented Lagrangian).
"""

from .gradient import MODES as MODES
from .gradient import GradResult as GradResult
from .gradient import choose_mode as choose_mode
from .gradient import evaluate as evaluate
from .gradient import gradient_function as gradient_function
from .objective import QUANTITIES as QUANTITIES
from .objective import Objective as Objective
from .objective import objective_value as objective_value
from .objective import predicted_margins as predicted_margins
