import os
import tempfile

import jax

import hafc_jax

# what the `hafc` entry point does: importing the package itself changes no global state
hafc_jax.enable_x64()
assert jax.config.jax_enable_x64
# the on-disk caches (trims, compilations) of this test session live in a fresh folder, shared
# by the tests and the CLI subprocesses they start, never in the user's own cache
os.environ.setdefault("HAFC_JAX_CACHE_DIR", tempfile.mkdtemp(prefix="hafc-test-cache-"))
