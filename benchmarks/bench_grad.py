"""Gradient of a long rollout vs the rollout itself: time ratio and memory.

Goal (issue 5): reverse-mode gradient of a 1000-step rollout on the ~43k-tet
sphere in <= 4x the forward rollout's time, memory <= 2 GB (each step and each
saved chunk is checkpointed). Both are run in this process, median of reps.
Memory is XLA's own estimate for the compiled programs (temp + argument +
output buffers), from ``compiled.memory_analysis()``.

    python benchmarks/bench_grad.py            # 43k tets, 1000 steps
    python benchmarks/bench_grad.py --quick    # 5k tets, 300 steps
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import wither_jax as wj

MESHES = Path(__file__).resolve().parents[1] / "data_synthetic" / "meshes"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--reps", type=int, default=3)
    args = p.parse_args()
    mesh, n_steps = ("sphere_r35mm_5k", 300) if args.quick else ("sphere_r35mm_43k", 1000)
    model = wj.load_model(MESHES / f"{mesh}.node")
    fruit = wj.load_fruit("apple")
    params = wj.make_params(model, fruit, dt=3600.0, temperature=25.0, rh=0.4)
    state = wj.init_state(model, params)

    def loss(theta):
        p = eqx.tree_at(lambda q: (q.ks, q.diffusivity), params, (theta[0], theta[1]))
        _, curve = wj.rollout(model, p, state, n_steps, 100)
        return jnp.sum(curve.observables.volume_m3) * 1e6

    theta = jnp.asarray([float(params.ks), float(params.diffusivity)], jnp.float32)
    fwd = jax.jit(loss).lower(theta).compile()
    grad = jax.jit(jax.value_and_grad(loss)).lower(theta).compile()
    times = {"forward": [], "value_and_grad": []}
    for _ in range(args.reps):
        for name, fn in (("forward", fwd), ("value_and_grad", grad)):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(theta))
            times[name].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in times.items()}

    def mem(compiled):
        m = compiled.memory_analysis()
        return (m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes) / 2**20

    g = grad(theta)[1]
    print(f"# bench_grad: {model.n_tets} tets, {n_steps} steps, float32, physical mode; machine: {platform.machine()}, jax {jax.__version__} on {jax.default_backend()}")
    print(f"# gradient finite: {bool(np.all(np.isfinite(np.asarray(g))))}")
    print("| tets | steps | forward s | value+grad s | ratio | forward MiB | value+grad MiB |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {model.n_tets} | {n_steps} | {med['forward']:.2f} | {med['value_and_grad']:.2f} | {med['value_and_grad'] / med['forward']:.2f} | {mem(fwd):.0f} | {mem(grad):.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
