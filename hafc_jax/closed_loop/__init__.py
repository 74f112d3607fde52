"""The closed loop: config, static structure, parameter pytree, one pure step under lax.scan.

- ``SimConfig`` (what a user writes) = ``Structure`` (static: the jit cache key) + numbers;
- ``RunParams``: the per-run scalars (``hafc_jax.parameters``), ``Params``: every number,
  nested by owner; ``simulate``/``simulate_batch`` take ``RunParams``, ``simulate_params``
  the nested ``Params`` (``resolve`` makes one).
"""

from ._build import BuildError as BuildError
from ._build import Built as Built
from ._build import build as build
from ._build import check_trim as check_trim
from ._config import ConfigError as ConfigError
from ._config import SimConfig as SimConfig
from ._config import load_config as load_config
from ._config import make_config as make_config
from ._config import parse_overrides as parse_overrides
from ._devices import batch_devices as batch_devices
from ._devices import chunk_rows as chunk_rows
from ._devices import chunk_sizes as chunk_sizes
from ._devices import run_chunked as run_chunked
from ._linear_loop import LinearLoopNumbers as LinearLoopNumbers
from ._linear_loop import linear_loop_numbers as linear_loop_numbers
from ._linear_loop import loop_parts_of_runs as loop_parts_of_runs
from ._linear_loop import parts_of_numbers as parts_of_numbers
from ._loop import LoopState as LoopState
from ._loop import initial_state as initial_state
from ._metrics import STATUS_DIVERGED as STATUS_DIVERGED
from ._metrics import STATUS_NAMES as STATUS_NAMES
from ._metrics import STATUS_NONFINITE as STATUS_NONFINITE
from ._metrics import STATUS_OK as STATUS_OK
from ._metrics import STATUS_TRIM_FAILED as STATUS_TRIM_FAILED
from ._metrics import History as History
from ._metrics import Metrics as Metrics
from ._metrics import Trajectory as Trajectory
from ._numbers import ConditionNumbers as ConditionNumbers
from ._numbers import ControllerModel as ControllerModel
from ._numbers import clear_condition_cache as clear_condition_cache
from ._numbers import condition_numbers as condition_numbers
from ._params import LearningParams as LearningParams
from ._params import Params as Params
from ._params import RunParams as RunParams
from ._params import check_params as check_params
from ._params import default_params as default_params
from ._params import expand_axis_groups as expand_axis_groups
from ._params import stack_params as stack_params
from ._simulate import check_precision as check_precision
from ._simulate import compiled as compiled
from ._simulate import compiled_batch as compiled_batch
from ._simulate import inputs as inputs
from ._simulate import ise_pitch as ise_pitch
from ._simulate import plant_of as plant_of
from ._simulate import resolve as resolve
from ._simulate import run as run
from ._simulate import run_condition as run_condition
from ._simulate import simulate as simulate
from ._simulate import simulate_batch as simulate_batch
from ._simulate import simulate_params as simulate_params
from ._structure import STRUCTURE_KEYS as STRUCTURE_KEYS
from ._structure import Structure as Structure
from ._structure import structure as structure
