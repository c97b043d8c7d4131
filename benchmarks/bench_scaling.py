"""JAX step time vs number of tets, ~1.6k to ~1M, and the log-log slope.

Meshes: fTetWild spheres (radius 35 mm, pytetwild 0.2.3) of ~1.6k, 6k, 22k
and 43k tets; above that, disjoint copies of the 43k sphere (4, 10 and 24
copies: 173k, 433k, 1.04M tets), since a single 1M-tet fTetWild mesh takes
longer than this benchmark's budget on 2 cores (244k tets took 25 s; 1M did
not finish in 5 min). Copies have the same per-tet work and valence as one
sphere, so the slope measures how the step scales, not mesh quality.

Float32, constant mode with diffusion; one jitted step; median of >= 7
repetitions (more for small meshes, ~3 s of samples per size) after warm-up.

    python benchmarks/bench_scaling.py                  # up to ~1M tets, shape
    python benchmarks/bench_scaling.py --quick          # up to 173k tets
    python benchmarks/bench_scaling.py --contraction thesis
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _stepbench import DT, K, D, jax_stepper, machine, median_ms, sphere, sphere_copies, time_call

SIZES = [("1.6k", None), ("6k", None), ("22k", None), ("43k", None), ("43k", 4), ("43k", 10), ("43k", 24)]


def time_size(nodes, tets, contraction, budget_s=3.0, min_reps=7, max_reps=40):
    step, params, state = jax_stepper(nodes, tets, contraction)
    box = {"s": state}

    def run():
        box["s"] = step(params, box["s"])
        box["s"].positions.block_until_ready()

    t0 = time.perf_counter()
    run()
    compile_s = time.perf_counter() - t0
    run()
    samples = []
    while len(samples) < max_reps and (len(samples) < min_reps or sum(samples) < budget_s):
        samples.append(time_call(run))
    return median_ms(samples), len(samples), compile_s


def cg_iterations(nodes, tets):
    """Jacobi-PCG iterations of the first step's diffusion solve (NumPy peer, float32).

    The JAX core does not expose its count; this is the same system, rule and
    dtype (the core starts from b/diag instead of phi, so it may differ by one or two).
    """
    from data_synthetic.peers.numpy_step import jacobi_pcg
    from data_synthetic.peers.reference_numpy import build_topology, diffusion_operator, water_loss

    topo = build_topology(nodes, tets)
    phi = water_loss(topo, np.ones(len(tets)), k=K, dt=DT).astype(np.float32)
    A = diffusion_operator(topo, D=D, dt=DT).tocsr().astype(np.float32)
    _, it = jacobi_pcg(A, (1.0 / A.diagonal()).astype(np.float32), topo.V0.astype(np.float32) * phi, phi)
    return it


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="sizes up to 173k tets")
    ap.add_argument("--contraction", default="shape", choices=("shape", "thesis"))
    args = ap.parse_args(argv)
    sizes = SIZES[:5] if args.quick else SIZES

    print(f"# bench_scaling: JAX step, float32, constant mode, contraction={args.contraction}")
    print(f"# machine: {machine()}")
    rows = []
    for name, copies in sizes:
        nodes, tets = sphere(name) if copies is None else sphere_copies(copies, name)
        label = name if copies is None else f"{copies} x {name}"
        ms, n, compile_s = time_size(nodes, tets, args.contraction)
        iters = cg_iterations(nodes, tets)
        rows.append((label, len(tets), ms, n, iters))
        print(f"#   {label}: {len(tets)} tets, {ms:.2f} ms/step (median of {n}), "
              f"{1e3 * ms / len(tets):.3f} us/tet, peer CG iterations {iters} (compile {compile_s:.1f} s)", flush=True)

    T = np.array([r[1] for r in rows], float)
    ms = np.array([r[2] for r in rows])
    slope, intercept = np.polyfit(np.log(T), np.log(ms), 1)
    big = T >= 2e4
    slope_big = np.polyfit(np.log(T[big]), np.log(ms[big]), 1)[0] if big.sum() >= 2 else float("nan")
    print()
    print("| mesh | tets | JAX ms/step | us/tet | reps | CG iterations (peer) |")
    print("|---|---|---|---|---|---|")
    for label, t, m, n, it in rows:
        print(f"| {label} | {t} | {m:.2f} | {1e3 * m / t:.3f} | {n} | {it} |")
    print()
    print(f"log-log slope (least squares, all sizes): {slope:.3f}; sizes >= 20k tets: {slope_big:.3f}")


if __name__ == "__main__":
    main()
