import contextlib
import os
import shutil
import sys
import tempfile

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

# Runtime type checking at test time (as optimistix's tests do): every function and
# class of `wither_jax` and `fitting` gets jaxtyping's `@jaxtyped(typechecker=beartype)`
# as it is imported, so the jaxtyping annotations (dtypes, shapes, shape names shared
# between arguments and the return value) are checked on each call; inside `jit`, once
# per trace. The hook must be in place before the first import of either package, hence
# here. (`pytest --jaxtyping-packages=wither_jax,fitting,beartype.beartype` does the
# same, but jaxtyping 0.3's option cannot carry a beartype configuration alongside more
# than one package.) `On`: every item of a container is checked, not one at random;
# `is_pep484_tower`: an int passes as a float, as for static checkers.
# WITHER_TYPECHECK=0 turns it off (e.g. to time the checks' overhead).
if os.environ.get("WITHER_TYPECHECK", "1") != "0":
    import jaxtyping

    _imported = sorted(p for p in ("wither_jax", "fitting") if p in sys.modules)
    if _imported:
        raise RuntimeError(f"imported before the jaxtyping import hook: {', '.join(_imported)}")
    jaxtyping.install_import_hook(
        ["wither_jax", "fitting"],
        "beartype.beartype(conf=beartype.BeartypeConf("
        "strategy=beartype.BeartypeStrategy.On, is_pep484_tower=True))",
    )

import jax  # noqa: E402

# Tests compare against finite differences and analytic solutions: float64.
# (The library never flips this flag itself; users opt in the same way.)
jax.config.update("jax_enable_x64", True)

# One persistent compilation cache for the whole run: both xdist workers and the CLI
# subprocesses (through the environment) load a program another process or an earlier
# module compiled (each module's programs are dropped after it, below), instead of
# compiling it again. In the system's temporary folder, per run (xdist's run id), and
# removed when the run ends (`pytest_sessionfinish`). Every program goes in, however quickly it
# compiled (the threshold 0): a module's small programs are compiled again by the next module
# that needs them (measured on 8 quick modules, one process: 72.5 -> 64.4 s and 66.0 -> 58.2 s CPU
# against the 0.5 s threshold).
_RUN = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"pid{os.getpid()}"
_OWN_CACHE = os.path.join(tempfile.gettempdir(), f"wither-jax-tests-{_RUN}")  # a cache the caller set is left alone
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _OWN_CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


def pytest_sessionfinish(session):
    if not os.environ.get("PYTEST_XDIST_WORKER"):  # the controller (or a run without xdist), once
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)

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


@pytest.fixture
def without_typecheck():
    """Turn the test-time type checks off for one test: for a test of a function's own
    validation (a `WitherInputError`) of an argument that its annotation rules out, so
    that the test sees what a caller sees."""
    import jaxtyping

    before = jaxtyping.config.jaxtyping_disable
    jaxtyping.config.update("jaxtyping_disable", True)
    yield
    jaxtyping.config.update("jaxtyping_disable", before)


@contextlib.contextmanager
def jax_config(**values):
    """Set JAX config values (``jax.config.update``) for the block; the old ones after it."""
    before = {name: jax.config.values[name] for name in values}
    for name, value in values.items():
        jax.config.update(name, value)
    try:
        yield
    finally:
        for name, value in before.items():
            jax.config.update(name, value)


def _xla_optimisations(on: bool):
    return jax_config(jax_disable_most_optimizations=not on)


def slow_unless(values, keep):
    """``parametrize`` values: those in ``keep`` run in `make test`, the others are marked slow
    (`make validate`). A tuple is one case of several argument names."""
    return [v if v in keep else pytest.param(*(v if isinstance(v, tuple) else (v,)), marks=pytest.mark.slow)
            for v in values]


@pytest.fixture(autouse=True, scope="module")
def _xla_optimisation(request):
    """A module with ``XLA_OPTIMISE = False`` compiles with XLA's optimisations off
    (``jax_disable_most_optimizations``): its tests are bound by compiling one-off
    programs, not by running them. Measured on the CI machine (2 workers, CPU-seconds):
    gradients 299 -> 165, rasteriser 187 -> 127, image offsets 167 -> 108, registration
    166 -> 121, the reference implementation 100 -> 75; one process, wall seconds: the polar
    rotation 11.1 -> 7.1, the analytic rasteriser 10.0 -> 7.4, the fit targets 9.5 -> 6.9,
    the shape preconditioners 20.2 -> 17.1, diffusion 8.6 -> 6.8, cameras 5.6 -> 4.1. A
    runtime-bound module keeps them (the curve fits: 128 -> 258 CPU-s; the flat shell 40 -> 61 s,
    the rollout counts 12 -> 20 s). The numbers tested are the same arithmetic, unfused."""
    with _xla_optimisations(getattr(request.module, "XLA_OPTIMISE", True)):
        yield


@pytest.fixture(autouse=True)
def _xla_optimisation_of_one_test(request):
    """``@pytest.mark.xla_optimise(True)`` on a runtime-bound test (a fit) in a module whose
    ``XLA_OPTIMISE = False``: that test compiles with XLA's optimisations (measured: the
    registration's joint fit 36.9 -> 26.7 s)."""
    marker = request.node.get_closest_marker("xla_optimise")
    if marker is None:
        yield
        return
    with _xla_optimisations(marker.args[0]):
        yield


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop every compiled program after each test module. XLA's CPU backend maps each
    executable's code separately; a whole run compiles thousands of programs and would
    pass the kernel's limit of 65,530 memory maps per process (measured: 46k after three
    test files), at which point LLVM segfaults mid-compilation."""
    yield
    jax.clear_caches()


# The longest modules first (measured durations, ~50-250 s each on the CI machine): with
# `--dist loadscope --no-loadscope-reorder` (the Makefile's) each module runs on one worker,
# handed out in collection order as workers come free, so a long module handed out last runs
# alone at the end while the other worker idles (measured: the last 3 % of the tests took ~2
# of 10 minutes; xdist's own reordering sorts by test count, not time). Longest first keeps
# both workers busy to the end. Ordered by a full `make test` on the 2-core machine (2026-12-25,
# 11:59, seconds per module, setup and teardown included): raster 88, outline 77, gradients 65,
# turns 59, fit CLI 41, image offsets 40, refine surface 34, shell Newton 31, contraction 29, batch
# run 28, batch sharded 28, README 27, flat shell 26, shell CLI 25, reference 25, curve fits 21, ...
LONGEST_FIRST = ("test_raster.py", "test_outline.py", "test_gradients.py", "test_turns.py", "test_fit_cli.py",
                 "test_image_offset.py", "test_refine_surface.py", "test_shell_newton.py", "test_contraction.py",
                 "test_batch_run.py", "test_batch_sharded.py", "test_readme.py", "test_shell_flat.py", "test_shell_cli.py",
                 "test_against_reference.py", "test_fit_curve.py", "test_cli.py", "test_notebook_01.py",
                 "test_photos_pipeline.py", "test_shape_preconditioner.py", "test_photos_fit.py", "test_compile_cache.py",
                 "test_notebook_04.py", "test_rollout_count.py", "test_raster_analytic.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order
