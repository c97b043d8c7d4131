import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import jax  # noqa: E402

# Tests compare against finite differences and analytic solutions: float64.
# (The library never flips this flag itself; users opt in the same way.)
jax.config.update("jax_enable_x64", True)
