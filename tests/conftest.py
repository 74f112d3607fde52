import jax

import hafc_jax

# what the `hafc` entry point does: importing the package itself changes no global state
hafc_jax.enable_x64()
assert jax.config.jax_enable_x64
