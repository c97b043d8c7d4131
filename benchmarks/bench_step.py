"""One step of the JAX core vs the Warp and NumPy peers, all in one process.

A ~43k-tet sphere (radius 35 mm, fTetWild via pytetwild 0.2.3, cached under
benchmarks/.cache/), constant loss mode with diffusion, float32, both
contractions. Each repetition times one step of every peer in turn
(interleaved, so machine noise hits all alike); the table gives the median
over the repetitions after a warm-up, and the ratios JAX/Warp and NumPy/JAX.

    python benchmarks/bench_step.py            # 30 repetitions
    python benchmarks/bench_step.py --quick    # 20 repetitions, 22k tets
    python benchmarks/bench_step.py --solve-scaling [--meshes 5k,43k,250k]

``--solve-scaling`` (issue 16): the ``solve`` contraction per preconditioner
against a ``shape`` step, interleaved in one process, on the sphere meshes of
data_synthetic/meshes (5k, 43k) and a ~250k-tet fTetWild sphere (cached under
benchmarks/.cache/; ~20 min to make on 2 cores), with the CG iterations of
each of 20 steps of skin-confined drying.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _stepbench import DT, K, D, jax_stepper, machine, median_ms, sphere, time_call


def bench(nodes, tets, contraction, reps, warmup, use_warp):
    from data_synthetic.peers.numpy_step import NumpyStep

    jstep, params, state = jax_stepper(nodes, tets, contraction)
    box = {"s": state}

    def run_jax():
        box["s"] = jstep(params, box["s"])
        box["s"].positions.block_until_ready()

    peers = {"JAX": run_jax}
    cg = {}
    if use_warp:
        from data_synthetic.peers.warp_step import WarpStep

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


SCALING_MESHES = {"5k": "sphere_r35mm_5k.node", "43k": "sphere_r35mm_43k.node", "250k": (5, 0.0155)}
# (label, preconditioner, assembled operator, warm start): the first is the solve before
# issue 16; "cold" starts each step's CG from zero instead of the previous step's move.
SOLVE_VARIANTS = (("jacobi, matrix-free, cold (before)", "jacobi", False, False), ("jacobi", "jacobi", True, True),
                  ("amg-v", "amg-v", True, True), ("amg, cold", "amg", True, False), ("amg", "amg", True, True))


def _scaling_model(name):
    import wither_jax as wj
    from _stepbench import CACHE, ROOT, RADIUS
    from data_synthetic.sphere_meshes import sphere_mesh

    spec = SCALING_MESHES[name]
    if isinstance(spec, str):
        return wj.load_model(ROOT / "data_synthetic" / "meshes" / spec)
    nodes, tets = sphere_mesh(radius=RADIUS, subdivisions=spec[0], edge_length_fac=spec[1], cache_dir=CACHE)
    return wj.Model.from_arrays(nodes, tets)


def bench_solve_scaling(name, reps, warmup, steps=20):
    """Per solve variant: median ms/step, ratio to a shape step, CG iterations (median, max over ``steps`` steps)."""
    import jax
    import wither_jax as wj
    from wither_jax import _contraction, _shape_solve

    model = _scaling_model(name)
    fruit = wj.builtin_fruits()["apple"]

    def params(contraction):
        return wj.make_params(model, fruit, mode="constant", contraction=contraction, rate=K, diffusivity=D, dt=DT,
                              dtype="float32")

    t0 = time.perf_counter()
    _shape_solve.solve_constants(model).amg
    setup_s = time.perf_counter() - t0
    cases, iters = {}, {}
    original = _contraction.solve_move
    try:
        for label, pre, assembled, warm in (("shape", None, True, True),) + SOLVE_VARIANTS:
            _shape_solve.ASSEMBLED, _shape_solve.PRECONDITIONER = assembled, pre or "amg"
            p = params("shape" if pre is None else "solve")
            s = wj.init_state(model, p)

            def solve_move(m, x, f, t, warm_start=None, preconditioner=None, pre=pre, warm=warm):
                return original(m, x, f, t, warm_start if warm else None, pre)

            if pre is not None:  # count the iterations of each step (a separate, counting program)
                its = iters.setdefault(label, [])

                def counting(m, x, f, t, warm_start=None, preconditioner=None, pre=pre, its=its, warm=warm):
                    w = warm_start if warm else None
                    jax.debug.callback(lambda i: its.append(int(i)), _shape_solve.cg_iterations(m, x, f, t, pre, w))
                    return original(m, x, f, t, w, pre)

                _contraction.solve_move = counting
                count = jax.jit(lambda p_, s_: wj.step(model, p_, s_))
                s_count = s
                for _ in range(steps):
                    s_count = count(p, s_count)
                jax.effects_barrier()
            _contraction.solve_move = solve_move
            fn = jax.jit(lambda p_, s_: wj.step(model, p_, s_))
            for _ in range(steps):  # from a moving mesh, as in bench_solve
                s = fn(p, s)
            cases[label] = (fn, p, s)
    finally:
        _contraction.solve_move = original
        _shape_solve.ASSEMBLED, _shape_solve.PRECONDITIONER = True, "amg"
    samples = {k: [] for k in cases}
    for i in range(warmup + reps):
        for k, (fn, p, s) in cases.items():
            t = time_call(lambda: fn(p, s).positions.block_until_ready())
            if i >= warmup:
                samples[k].append(t)
    ms = {k: median_ms(v) for k, v in samples.items()}
    rows = [(label, ms[label], ms[label] / ms["shape"], int(np.median(iters[label])), max(iters[label]))
            for label, *_ in SOLVE_VARIANTS]
    return model, ms["shape"], rows, setup_s


def main_solve_scaling(meshes, reps, warmup):
    print(f"# bench_step --solve-scaling: float32, constant mode (k={K:g}/s, D={D:g} m^2/s, dt={DT:g} s), "
          f"median of {reps} interleaved after {warmup} warm-up, from step 20")
    print(f"# machine: {machine()}")
    out = []
    for name in meshes:
        model, shape_ms, rows, setup_s = bench_solve_scaling(name, reps, warmup)
        out.append((name, model, shape_ms, rows, setup_s))
        print(f"#   {name}: {len(model.tets)} tets, {model.n_nodes} nodes, shape {shape_ms:.2f} ms, "
              f"AMG setup {setup_s:.2f} s", flush=True)
        for label, ms, ratio, it, it_max in rows:
            print(f"#     solve, {label}: {ms:.2f} ms = {ratio:.2f}x shape, CG iterations/step {it} (max {it_max})", flush=True)
    print()
    print("| tets | nodes | shape ms | solve variant | ms/step | x shape | CG iterations/step (median, max) |")
    print("|---|---|---|---|---|---|---|")
    for name, model, shape_ms, rows, _ in out:
        for label, ms, ratio, it, it_max in rows:
            print(f"| {len(model.tets)} | {model.n_nodes} | {shape_ms:.2f} | {label} | {ms:.2f} | {ratio:.2f} | {it}, {it_max} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="22k tets, 20 repetitions")
    ap.add_argument("--reps", type=int, default=None)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--no-warp", action="store_true", help="skip the Warp peer")
    ap.add_argument("--solve-scaling", action="store_true", help="the solve contraction per preconditioner and mesh size")
    ap.add_argument("--meshes", default="5k,43k,250k", help="with --solve-scaling: of 5k, 43k, 250k")
    args = ap.parse_args(argv)
    if args.solve_scaling:
        return main_solve_scaling(args.meshes.split(","), args.reps or 10, args.warmup)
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
    print("| contraction | tets | JAX ms/step | Warp ms/step | NumPy ms/step | JAX/Warp | NumPy/JAX |")
    print("|---|---|---|---|---|---|---|")
    for contraction, ms, _, _, _ in rows:
        w = ms.get("Warp", float("nan"))
        print(f"| {contraction} | {len(tets)} | {ms['JAX']:.2f} | {w:.2f} | {ms['NumPy']:.2f} | "
              f"{ms['JAX'] / w:.2f} | {ms['NumPy'] / ms['JAX']:.2f} |")


if __name__ == "__main__":
    main()
