"""Batch throughput: fruit-steps per second of batched layouts vs runs one after another.

256 parameter sets (Latin hypercube over Ks, D, T, RH, loss scale) on the
embedded ~5k-tet apple, every comparison in this one process, median of reps
(reps interleaved across layouts, so load on a shared machine hits all alike):

* ``sequential``: one jitted rollout per run, 256 calls one after another;
* ``vmap-B``: chunks of B runs, each one jitted vmapped rollout (1 device);
* ``map-B/k``: chunks of B runs, ``lax.map`` over groups of k vmapped runs
  (k = 1: a scan over single runs, no vmap -- `run_batch`'s default on CPUs);
* ``inner-axis``: runs as the trailing axis (``vmap(step, in_axes=-1)`` inside
  the time scan; an experiment, final state only);
* ``shard2-...``: the same chunks sharded over 2 devices with ``shard_map``
  (needs ``--devices 2``, which forces 2 host-platform devices on a CPU).

    python benchmarks/bench_batch.py                 # full: 256 runs, 24 steps, 3 reps
    python benchmarks/bench_batch.py --runs 32 --steps 12 --reps 1   # quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time


def _args():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=256)
    p.add_argument("--steps", type=int, default=24, help="steps per run (dt = 3600 s)")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--devices", type=int, default=2, help="forced host devices (CPU) for the sharded layouts")
    p.add_argument("--layouts", default=None, help="comma-separated subset of layout names")
    p.add_argument("--json", default=None, help="write the numbers here too")
    p.add_argument("--quick", action="store_true", help="a smoke run (what `make bench` runs): 32 runs, one repetition")
    a = p.parse_args()
    if a.quick:
        a.runs, a.reps = min(a.runs, 32), 1
    return a


def main() -> int:
    args = _args()
    if args.devices > 1 and "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={args.devices}").strip()
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    import wither_jax as wj
    from wither_jax.batch import batch_params, local_mesh, parse_sweep, run_batch

    model, _ = wj.load_default_apple()
    sweep = parse_sweep({
        "method": "lhs", "samples": args.runs, "steps": args.steps, "save_every": args.steps, "seed": 1,
        "parameters": {"ks": {"min": 8.0, "max": 30.0}, "diffusivity": {"min": 1e-10, "max": 2e-9, "log": True},
                       "temperature": {"min": 5.0, "max": 30.0}, "rh": {"min": 0.4, "max": 0.9},
                       "loss_multiplier": {"min": 0.5, "max": 2.0}},
    })
    ids = np.arange(sweep.n_runs)
    all_params = batch_params(model, sweep, ids)
    seeds = sweep.run_seed(ids)
    n, steps = sweep.n_runs, sweep.n_steps
    dev = jax.devices()
    mesh1 = local_mesh(dev[:1])
    mesh2 = local_mesh(dev[:2]) if len(dev) >= 2 else None

    single = eqx.filter_jit(lambda p, s: wj.rollout(model, p, s, steps, steps)[1].observables.volume_m3)
    per_run = [jax.tree.map(lambda x: x[i], all_params) for i in range(n)]
    states = [wj.init_state(model, per_run[i], seed=int(seeds[i])) for i in range(n)]

    def sequential():
        out = [single(per_run[i], states[i]) for i in range(n)]
        jax.block_until_ready(out)

    def chunked(b, mesh, inner=None):
        chunks = [ids[i : i + b] for i in range(0, n, b)]
        sub = [(jax.tree.map(lambda x: x[c], all_params), seeds[c]) for c in chunks]

        def go():
            for p, s in sub:
                run_batch(model, p, s, steps, steps, mesh=mesh, inner=inner)  # inner=None: vmap

        return go

    def inner_axis(b):
        step = jax.vmap(lambda p, s: wj.step(model, p, s), in_axes=-1, out_axes=-1)

        @eqx.filter_jit
        def roll(p, s):
            s, _ = jax.lax.scan(lambda c, _: (step(p, c), None), s, None, length=steps)
            return s.positions

        sub = []
        for i in range(0, n, b):
            p = jax.tree.map(lambda x: jnp.moveaxis(x[i : i + b], 0, -1), all_params)
            s = jax.vmap(lambda q, k: wj.init_state(model, q, seed=k))(jax.tree.map(lambda x: x[i : i + b], all_params), jnp.asarray(seeds[i : i + b]))
            sub.append((p, jax.tree.map(lambda x: jnp.moveaxis(x, 0, -1) if x.ndim > 0 else x, s)))

        def go():
            jax.block_until_ready([roll(p, s) for p, s in sub])

        return go

    layouts = {"sequential": sequential}
    for b in (8, 32, 256):
        if b <= n:
            layouts[f"vmap-{b}"] = chunked(b, mesh1)
    for b, k in ((256, 1), (256, 8), (256, 32)):
        if b <= n:
            layouts[f"map-{b}/{k}"] = chunked(b, mesh1, k)
    layouts["inner-axis-32"] = inner_axis(min(32, n))
    if mesh2 is not None:
        for b in (16, 64, 256):
            if b <= n:
                layouts[f"shard2-vmap-{b}"] = chunked(b, mesh2)
        if n >= 256:
            layouts["shard2-map-256/16"] = chunked(256, mesh2, 16)
        for b in (32, 256):
            if b <= n:
                layouts[f"shard2-map-{b}/1"] = chunked(b, mesh2, 1)
    if args.layouts:
        keep = args.layouts.split(",")
        layouts = {k: v for k, v in layouts.items() if k in keep or k == "sequential"}

    print(f"# {n} runs x {steps} steps, {model.n_tets} tets, {len(dev)} devices ({dev[0].platform}), "
          f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, jax {jax.__version__}", flush=True)
    for name, fn in layouts.items():  # compile / warm up
        t = time.perf_counter()
        fn()
        print(f"  warm-up {name}: {time.perf_counter() - t:.1f} s", flush=True)
    times = {k: [] for k in layouts}
    for _ in range(args.reps):
        for name, fn in layouts.items():
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    base = float(np.median(times["sequential"]))
    results = {}
    print(f"{'layout':>20} {'median s':>9} {'fruit-steps/s':>14} {'vs sequential':>14}")
    for name, ts in times.items():
        med = float(np.median(ts))
        results[name] = {"median_s": med, "fruit_steps_per_s": n * steps / med, "speedup": base / med, "times": ts}
        print(f"{name:>20} {med:9.2f} {n * steps / med:14.0f} {base / med:13.2f}x", flush=True)
    if mesh2 is not None:
        best1 = min((k for k in results if k.startswith(("vmap", "map"))), key=lambda k: results[k]["median_s"])
        best2 = min((k for k in results if k.startswith("shard2")), key=lambda k: results[k]["median_s"], default=None)
        if best2:
            print(f"sharded speed-up on 2 devices: {best2} vs {best1}: {results[best1]['median_s'] / results[best2]['median_s']:.2f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": n, "steps": steps, "tets": model.n_tets, "devices": len(dev), "results": results}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
