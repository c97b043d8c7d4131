"""Shared helpers of the benchmarks: cached sphere meshes, JAX step setup, timing."""

from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CACHE = Path(__file__).resolve().parent / ".cache"  # gitignored (its own .gitignore)

from data_synthetic.sphere_meshes import replicate, sphere_mesh  # noqa: E402

RADIUS = 0.035
# (icosphere subdivisions, fTetWild edge_length_fac) -> approximate tet count
SPHERES = {
    "1.6k": (2, 0.2),
    "6k": (3, 0.05),
    "22k": (3, 0.035),
    "43k": (4, 0.025),
}
# Benchmark parameters (constant mode): 1 %/100 s loss at the skin faces,
# apple-like moisture diffusivity, one-hour steps.
K, D, DT = 1e-5, 5e-10, 3600.0


def sphere(name: str):
    sub, fac = SPHERES[name]
    return sphere_mesh(radius=RADIUS, subdivisions=sub, edge_length_fac=fac, cache_dir=CACHE)


def sphere_copies(copies: int, base: str = "43k"):
    nodes, tets = sphere(base)
    return replicate(nodes, tets, copies)


def jax_stepper(nodes, tets, contraction, dtype="float32"):
    """(jitted step(params, state) -> state, params, state) for the JAX core."""
    import jax
    import jax.numpy as jnp

    import wither_jax as wj

    model = wj.Model.from_arrays(nodes, tets)
    fruit = wj.builtin_fruits()["apple"]
    params = wj.make_params(model, fruit, mode="constant", contraction=contraction, rate=K,
                            diffusivity=D, dt=DT, dtype=jnp.dtype(dtype))
    state = wj.init_state(model, params)
    step = jax.jit(lambda p, s: wj.step(model, p, s))
    return step, params, state


def time_call(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def median_ms(samples) -> float:
    return 1e3 * statistics.median(samples)


def machine() -> str:
    import jax

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, "
            f"jax {jax.__version__} on {jax.default_backend()}")
