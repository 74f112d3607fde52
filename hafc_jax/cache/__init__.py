"""On-disk caches that take the cold start out of a run (issue 10 item 3), kept apart from the
pure code: nothing in ``hafc_jax.aircraft`` does I/O; this package does, and only here.

- :func:`cached_trim_and_linearize`: trims and linear models of the GTM T2 on disk, keyed by the
  model data, the condition and the aircraft code version;
- :func:`enable_compilation_cache`: JAX's persistent compilation cache in the same folder.

Both live in the user cache folder :func:`cache_dir` (``$HAFC_JAX_CACHE_DIR``, default
``~/.cache/hafc_jax``); ``HAFC_JAX_CACHE=0`` switches both off. Importing this package does not
import JAX.
"""

from ._paths import CACHE_DIR_ENV as CACHE_DIR_ENV
from ._paths import CACHE_SWITCH_ENV as CACHE_SWITCH_ENV
from ._paths import cache_dir as cache_dir
from ._paths import cache_enabled as cache_enabled
from .compilation import enable_compilation_cache as enable_compilation_cache
from .trims import cached_trim_and_linearize as cached_trim_and_linearize
from .trims import code_version as code_version
from .trims import model_data_hash as model_data_hash
from .trims import trim_cache_key as trim_cache_key
from .trims import trim_cache_path as trim_cache_path
