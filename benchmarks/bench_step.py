"""One step of the JAX core vs the Warp and NumPy peers, all in one process.

A ~43k-tet sphere (radius 35 mm, fTetWild via pytetwild 0.2.3, cached under
benchmarks/.cache/), constant loss mode with diffusion, float32, both
contractions. Each repetition times one step of every peer in turn
(interleaved, so machine noise hits all alike); the table gives the median
over the repetitions after a warm-up, and the ratios JAX/Warp and NumPy/JAX.

    python benchmarks/bench_step.py            # 30 repetitions
    python benchmarks/bench_step.py --quick    # 20 repetitions, 22k tets
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _stepbench import DT, K, D, jax_stepper, machine, median_ms, sphere, time_call


def bench(nodes, tets, contraction, reps, warmup, use_warp):
    from numpy_step import NumpyStep

    jstep, params, state = jax_stepper(nodes, tets, contraction)
    box = {"s": state}

    def run_jax():
        box["s"] = jstep(params, box["s"])
        box["s"].positions.block_until_ready()

    peers = {"JAX": run_jax}
    cg = {}
    if use_warp:
        from warp_step import WarpStep

        wsim = WarpStep(nodes, tets, k=K, D=D, dt=DT, contraction=contraction)
        peers["Warp"] = wsim.step
        cg["Warp"] = wsim
    nsim = NumpyStep(nodes, tets, k=K, D=D, dt=DT, contraction=contraction)
    peers["NumPy"] = nsim.step
    cg["NumPy"] = nsim

    t0 = time.perf_counter()
    run_jax()  # compile
    compile_s = time.perf_counter() - t0
    for _ in range(warmup):
        for fn in peers.values():
            fn()
    samples = {name: [] for name in peers}
    for _ in range(reps):
        for name, fn in peers.items():
            samples[name].append(time_call(fn))
    ms = {name: median_ms(s) for name, s in samples.items()}
    spread = {name: (1e3 * np.percentile(s, 25), 1e3 * np.percentile(s, 75)) for name, s in samples.items()}
    iters = {name: sim.last_cg_iters for name, sim in cg.items()}
    return ms, spread, iters, compile_s


def bench_solve(nodes, tets, reps, warmup):
    """Median ms of a ``solve`` step and of a ``shape`` step, interleaved. The state is
    advanced 20 steps first so that CG starts from a moving mesh, not from rest."""
    steps = {c: jax_stepper(nodes, tets, c) for c in ("solve", "shape")}
    states = {}
    for c, (fn, p, s) in steps.items():
        for _ in range(20):
            s = fn(p, s)
        states[c] = s
    samples = {c: [] for c in steps}
    for i in range(warmup + reps):
        for c, (fn, p, _) in steps.items():
            t = time_call(lambda: fn(p, states[c]).positions.block_until_ready())
            if i >= warmup:
                samples[c].append(t)
    return median_ms(samples["solve"]), median_ms(samples["shape"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="22k tets, 20 repetitions")
    ap.add_argument("--reps", type=int, default=None)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--no-warp", action="store_true", help="skip the Warp peer")
    args = ap.parse_args(argv)
    reps = args.reps or (20 if args.quick else 30)
    use_warp = not args.no_warp
    if use_warp:
        try:
            import warp  # noqa: F401
        except ImportError:
            print("warp-lang not installed: skipping the Warp peer (pip install wither-jax[bench])")
            use_warp = False

    nodes, tets = sphere("22k" if args.quick else "43k")
    print(f"# bench_step: {len(tets)} tets, {len(nodes)} nodes, float32, constant mode "
          f"(k={K:g}/s, D={D:g} m^2/s, dt={DT:g} s), median of {reps} after {args.warmup} warm-up")
    print(f"# machine: {machine()}")
    rows = []
    for contraction in ("shape", "thesis"):
        ms, spread, iters, compile_s = bench(nodes, tets, contraction, reps, args.warmup, use_warp)
        rows.append((contraction, ms, spread, iters, compile_s))
        print(f"#   {contraction}: " + ", ".join(f"{n} {v:.2f} ms (IQR {spread[n][0]:.2f}-{spread[n][1]:.2f})"
                                                 for n, v in ms.items())
              + f"; CG iterations/step {iters}; JAX compile {compile_s:.1f} s", flush=True)

    solve_ms, shape_ms = bench_solve(nodes, tets, reps, args.warmup)
    print(f"#   solve (JAX only, no peer implements it): {solve_ms:.2f} ms vs shape {shape_ms:.2f} ms "
          f"in the same loop = {solve_ms / shape_ms:.2f}x", flush=True)

    print()
    print(f"| contraction | tets | JAX ms/step | Warp ms/step | NumPy ms/step | JAX/Warp | NumPy/JAX |")
    print(f"|---|---|---|---|---|---|---|")
    for contraction, ms, _, _, _ in rows:
        w = ms.get("Warp", float("nan"))
        print(f"| {contraction} | {len(tets)} | {ms['JAX']:.2f} | {w:.2f} | {ms['NumPy']:.2f} | "
              f"{ms['JAX'] / w:.2f} | {ms['NumPy'] / ms['JAX']:.2f} |")


if __name__ == "__main__":
    main()
