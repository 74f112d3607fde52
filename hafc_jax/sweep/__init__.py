"""Sweeps: spec (TOML) -> grid -> chunks -> runner (results streamed to HDF5 by hafc_jax.io)."""

from .chunking import auto_batch_size as auto_batch_size
from .grid import Grid as Grid
from .grid import expand as expand
from .plan import Engine as Engine
from .plan import Options as Options
from .plan import SweepReport as SweepReport
from .runner import run_sweep as run_sweep
from .spec import DEFAULT_OUTPUT as DEFAULT_OUTPUT
from .spec import SpecError as SpecError
from .spec import SweepSpec as SweepSpec
from .spec import default_map_spec as default_map_spec
from .spec import default_spec as default_spec
from .spec import load_spec as load_spec
from .spec import loads_spec as loads_spec
from .spec import resolve_base as resolve_base
