"""Time per row of the skin shell's relaxation at ~10k, 50k and 200k skin triangles (issue 13).

A "row" is what a saved row of a run does: the mismatch grows a little (here
by ``--increment`` of itself) and the shell is relaxed again, warm-started
from the previous row's displacement, until the largest per-vertex force
residual (`RelaxInfo.force_residual`) is below ``--tol`` (checked every
``--chunk`` steps; ``--as-is`` runs `relax` unchanged instead, whose
optimistix Cauchy test at rtol = 1e-7 is rarely met on a sphere, so it runs
to ``--cap`` steps; ``--stationary`` runs `relax_until_stationary`, as a
``wither simulate --skin shell`` row does). Per size: a geodesic sphere (R = 1)
of 20 n² triangles, the wavelength set to 8 mean edges (the issue's default
resolution), h = λ/20 (Ē_s/Ē_f = 97, ε_c = 0.025), the first row relaxed from
a seeded ``--seed-h`` (1e-3) h perturbation at twice the sphere's estimated onset (`sphere_onset`) (not timed: it
also compiles; ``--first-steps`` steps: a force test would stop at once
on the unbuckled saddle), ``--warmup-rows`` untimed rows (the pattern goes on forming
for rows after the first, and for how many depends on the trajectory from the seed:
the same on one host, run to run, but not from host to host; they are printed, not
timed into the median), then
``--reps`` timed rows. Also timed: one energy+gradient
evaluation (jit), so that the time per L-BFGS iteration splits into the cost
of the function and the number of iterations.

    .venv/bin/python benchmarks/bench_skin.py [--quick] [--reps 3] [--sizes 22,50,100]
        [--solver lbfgs|lbfgs20|lbfgs40|ncg]

``--solver`` other than ``lbfgs`` (what `wither_jax.shell._relax.relax` uses)
runs the same problem through another optimistix solver with the same
scaling and tolerances, to compare settings without editing ``_relax.py``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402

from wither_jax.shell._energy import ShellMaterial, ShellRest, make_foundation, shell_energy  # noqa: E402
from wither_jax.shell._mesh import ShellMesh, geodesic_sphere  # noqa: E402
from wither_jax.shell._relax import RelaxInfo, force_residual, relax, relax_until_stationary  # noqa: E402


def material_for(wavelength: float, h_over_lambda: float = 0.05, nu_s: float = 0.3, nu_f: float = 0.45) -> ShellMaterial:
    """A skin of thickness h = wavelength × h_over_lambda whose predicted λ is ``wavelength`` (E_f = 1)."""
    h = wavelength * h_over_lambda
    ratio = 3.0 * (1.0 / (2 * np.pi * h_over_lambda)) ** 3  # Ē_s / Ē_f
    return ShellMaterial(h, ratio * (1 - nu_s**2) / (1 - nu_f**2), nu_s, 1.0, nu_f)


def sphere_onset(material: ShellMaterial, radius: float) -> float:
    """Estimated onset of wrinkling of the skin on a sphere shrinking under it (equibiaxial), strain.

    The flat film's equibiaxial onset ε_c/(1+ν_s), raised by curvature (N_c = 2√(B(K + Ē_s h/R²)) + G
    against 3 B k₀²) and by the uniform lift-off of the skin against the foundation's springs, which
    relieves the fraction Ē_s(1+ν_s)h/R² / (K + Ē_s(1+ν_s)h/R²) of the mismatch. (At 8 edges a
    wavelength on the 10k sphere, R/λ = 2.3 and this is 2.1 ε_eq; 1.19 ε_eq at 50k, 1.05 at 200k.)
    """
    th = material.theory
    c = 12.0 / (material.thickness**2 * th.wavenumber**4 * radius**2)
    stretch = th.skin_bar * (1.0 + material.skin_poisson) * material.thickness / radius**2
    relief = stretch / (th.winkler_stiffness + stretch)
    return th.onset_strain / (1.0 + material.skin_poisson) * (2.0 * np.sqrt(1.0 + c) + 1.0) / 3.0 / (1.0 - relief)


SOLVERS = {
    "lbfgs": lambda: optx.LBFGS(rtol=1e-7, atol=1e-9),
    "lbfgs20": lambda: optx.LBFGS(rtol=1e-7, atol=1e-9, history_length=20),
    "lbfgs40": lambda: optx.LBFGS(rtol=1e-7, atol=1e-9, history_length=40),
    "ncg": lambda: optx.NonlinearCG(rtol=1e-7, atol=1e-9),
}


@eqx.filter_jit
def relax_with(solver, rest, foundation, material, d0, rest_scale, max_steps: int = 4000):
    """`relax`'s problem (same scaling) with another optimistix minimiser."""
    h = material.thickness
    th = material.theory
    e_unit = 0.5 * (0.5 * th.flesh_bar * th.wavenumber) * h * h * jnp.sum(foundation.vertex_area)
    sol = optx.minimise(lambda y, _: shell_energy(rest, foundation, material, y * h, rest_scale) / e_unit,
                        solver, d0 / h, max_steps=max_steps, throw=False)
    d = sol.value * h
    return d, RelaxInfo(steps=sol.stats["num_steps"], energy=shell_energy(rest, foundation, material, d, rest_scale),
                        energy_start=shell_energy(rest, foundation, material, d0, rest_scale),
                        force_residual=force_residual(rest, foundation, material, d, rest_scale),
                        converged=(sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(d)))


def relax_to(run, rest, fo, material, d, rest_scale, tol, cap, chunk):
    """Relax in chunks of ``chunk`` L-BFGS steps until the force residual is below ``tol`` (or ``cap`` steps).

    Each chunk restarts L-BFGS (its history is lost), so short chunks cost steps (RESULTS.md,
    "Skin shell speed").
    Returns ``(d, steps, info)``.
    """
    steps = 0
    while True:
        d, info = run(rest, fo, material, d, rest_scale, chunk)
        steps += int(info.steps)
        if float(info.force_residual) < tol or steps >= cap or not bool(jnp.all(jnp.isfinite(d))):
            return d, steps, info


def bench_size(frequency: int, reps: int, increment: float, solver: str, tol: float, cap: int, chunk: int,
               as_is: bool, first_steps: int, warmup_rows: int, seed_h: float = 1e-3, seed: int = 0,
               stationary: bool = False) -> dict:
    v, f = geodesic_sphere(frequency)
    edge = float(np.mean(np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=-1)))
    material = material_for(8.0 * edge)
    mesh = ShellMesh.closed(f, len(v))
    rest = ShellRest.build(mesh, v)
    rest_scale = jnp.ones(len(f))
    eps = 2.0 * sphere_onset(material, 1.0)
    if solver == "lbfgs":
        def run(rest, fo, material, d, rs, max_steps):
            return relax(rest, fo, material, d, rs, max_steps=max_steps)
    else:
        def run(rest, fo, material, d, rs, max_steps):
            return relax_with(SOLVERS[solver](), rest, fo, material, d, rs, max_steps=max_steps)

    # One energy + gradient evaluation, compiled (the arrays as arguments, as in relax).
    fo = make_foundation(rest, v * (1 - eps), material=material)
    vg = jax.jit(jax.value_and_grad(lambda dd, r, fd, rs: shell_energy(r, fd, material, dd, rs)))
    d0 = jnp.asarray(np.random.default_rng(seed).normal(size=v.shape) * seed_h * material.thickness)
    jax.block_until_ready(vg(d0, rest, fo, rest_scale))
    t_eval, c_eval = [], []
    for _ in range(5):
        t, c = time.perf_counter(), time.process_time()
        jax.block_until_ready(vg(d0, rest, fo, rest_scale))
        t_eval.append(time.perf_counter() - t)
        c_eval.append(time.process_time() - c)
    eval_ms = 1e3 * statistics.median(t_eval)
    eval_cpu_ms = 1e3 * statistics.median(c_eval)

    # The first row grows the pattern from the seed: a fixed number of steps, since a force test would
    # stop at once on the unbuckled state (a saddle, whose forces are as small as the seed).
    t = time.perf_counter()
    d, info = run(rest, fo, material, d0, rest_scale, cap if as_is else first_steps)
    jax.block_until_ready(d)
    first = dict(s=time.perf_counter() - t, steps=int(info.steps), residual=float(info.force_residual))
    if not (as_is or stationary):
        jax.block_until_ready(run(rest, fo, material, d, rest_scale, chunk)[0])  # compiles the rows' chunk
    rows, warmup = [], []
    for k in range(warmup_rows + reps):
        eps *= 1.0 + increment
        fo = make_foundation(rest, v * (1 - eps), material=material)
        jax.block_until_ready(fo)
        t, c = time.perf_counter(), time.process_time()
        if as_is:  # the lead's relax unchanged: until its own test or max_steps
            d_new, info = run(rest, fo, material, d, rest_scale, cap)
            steps = int(info.steps)
        elif stationary:  # what `wither simulate --skin shell` runs for a row, with its defaults
            d_new, info, steps = relax_until_stationary(rest, fo, material, d, rest_scale, max_steps=cap)
        else:
            d_new, steps, info = relax_to(run, rest, fo, material, d, rest_scale, tol, cap, chunk)
        jax.block_until_ready(d_new)
        dt = time.perf_counter() - t
        (warmup if k < warmup_rows else rows).append(
            dict(s=dt, cpu=time.process_time() - c, steps=steps, converged=bool(info.converged),
                 residual=float(info.force_residual), decreased=float(info.energy) <= float(info.energy_start)))
        d = d_new
    med = statistics.median(r["s"] for r in rows)
    med_steps = statistics.median(r["steps"] for r in rows)
    return dict(faces=len(f), vertices=len(v), edge=edge, eval_ms=eval_ms, eval_cpu_ms=eval_cpu_ms, first=first,
                warmup=warmup, rows=rows, row_s=med, row_cpu_s=statistics.median(r["cpu"] for r in rows),
                steps=med_steps, ms_per_step=1e3 * statistics.median(r["s"] / max(r["steps"], 1) for r in rows))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the ~10k-triangle sphere")
    ap.add_argument("--reps", type=int, default=3, help="timed rows per size (median)")
    ap.add_argument("--sizes", default="22,50,100", help="geodesic frequencies n (20 n² triangles)")
    ap.add_argument("--increment", type=float, default=0.02, help="relative mismatch increment per row")
    ap.add_argument("--solver", default="lbfgs", choices=sorted(SOLVERS))
    ap.add_argument("--tol", type=float, default=0.05, help="a row is done when the force residual is below this")
    ap.add_argument("--cap", type=int, default=4000, help="most L-BFGS steps per row")
    ap.add_argument("--seed-h", type=float, default=1e-3, help="the first row's seed perturbation, h")
    ap.add_argument("--first-steps", type=int, default=2500, help="L-BFGS steps of the untimed first row")
    ap.add_argument("--warmup-rows", type=int, default=3,
                    help="untimed rows after the first, while the pattern still forms (printed, not in the median)")
    ap.add_argument("--chunk", type=int, default=100,
                    help="steps between residual checks (each check restarts L-BFGS: at 10, a warm row took 7-14x the steps)")
    ap.add_argument("--as-is", action="store_true",
                    help="rows run relax() unchanged (its own stopping test, max_steps = --cap)")
    ap.add_argument("--stationary", action="store_true",
                    help="rows run relax_until_stationary (what a `wither simulate --skin shell` row runs: chunks of "
                         "100, at least 300 steps, force or energy-plateau test), max_steps = --cap")
    args = ap.parse_args()
    if args.stationary and (args.as_is or args.solver != "lbfgs"):
        ap.error("--stationary runs the library's own relaxation: not with --as-is or --solver")
    sizes = [22] if args.quick else [int(s) for s in args.sizes.split(",")]
    print(f"# bench_skin: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs visible, "
          f"jax {jax.__version__} on {jax.devices()[0].platform}, float64, solver {args.solver}, "
          f"row = +{100 * args.increment:g} % mismatch, warm start, "
          + ("relax() as is" if args.as_is else "relax_until_stationary() as a run does" if args.stationary else f"until force residual < {args.tol:g} (checked every {args.chunk} steps)")
          + f", median of {args.reps}")
    print("| triangles | vertices | eval+grad ms (CPU ms) | first row: s, steps | row s (median) | row CPU s | steps/row "
          "| ms/step | converged (optx) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|:--|")
    results = []
    for n in sizes:
        r = bench_size(n, args.reps, args.increment, args.solver, args.tol, args.cap, args.chunk, args.as_is, args.first_steps,
                       args.warmup_rows, args.seed_h, stationary=args.stationary)
        results.append(r)
        conv = "/".join("y" if x["converged"] else "n" for x in r["rows"])
        print(f"| {r['faces']} | {r['vertices']} | {r['eval_ms']:.1f} ({r['eval_cpu_ms']:.0f}) | "
              f"{r['first']['s']:.1f}, {r['first']['steps']} "
              f"(res. {r['first']['residual']:.2f}) | "
              f"{r['row_s']:.2f} | {r['row_cpu_s']:.2f} | {r['steps']:.0f} | {r['ms_per_step']:.1f} | {conv} |", flush=True)
        for kind, x in [("warm-up row", x) for x in r["warmup"]] + [("row", x) for x in r["rows"]]:
            print(f"#   {kind}: {x['s']:.2f} s ({x['cpu']:.2f} s CPU), {x['steps']} steps, residual {x['residual']:.2e}, "
                  f"energy decreased {x['decreased']}", flush=True)
    if len(results) > 1:
        lf = np.log([r["faces"] for r in results])
        for key in ("eval_ms", "eval_cpu_ms", "ms_per_step", "row_s", "row_cpu_s"):
            slope = np.polyfit(lf, np.log([r[key] for r in results]), 1)[0]
            print(f"# scaling of {key} with triangles: exponent {slope:.2f}")


if __name__ == "__main__":
    main()
