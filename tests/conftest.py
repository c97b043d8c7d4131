import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import jax  # noqa: E402

# Tests compare against finite differences and analytic solutions: float64.
# (The library never flips this flag itself; users opt in the same way.)
jax.config.update("jax_enable_x64", True)

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

MESHES = Path(__file__).resolve().parent.parent / "data_synthetic" / "meshes"


@pytest.fixture(scope="session")
def sphere_1k():
    """A 35 mm sphere of ~1k tets (TetGen files in data_synthetic/meshes)."""
    import wither_jax as wj

    return wj.load_model(MESHES / "sphere_r35mm_1k.node")


@pytest.fixture(scope="session")
def sphere_5k():
    """A 35 mm sphere of ~4.5k tets."""
    import wither_jax as wj

    return wj.load_model(MESHES / "sphere_r35mm_5k.node")


@pytest.fixture(scope="session")
def apple_fruit():
    import wither_jax as wj

    return wj.load_fruit("apple")


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop every compiled program after each test module. XLA's CPU backend maps each
    executable's code separately; a whole run compiles thousands of programs and would
    pass the kernel's limit of 65,530 memory maps per process (measured: 46k after three
    test files), at which point LLVM segfaults mid-compilation."""
    yield
    jax.clear_caches()
