"""A skin shell on a shrinking sphere under growing mismatch: dimples → labyrinth ridges → folds (issue 13).

The flesh (the anchors) shrinks to (1 - ε) of the skin's rest radius while the
skin keeps its size (rest_scale = 1), for ε/ε_eq = 1.4, 2, 4, 8, 16 where
ε_eq = ε_c/(1+ν_s) is the flat film's onset under equibiaxial mismatch (its
membrane force is Ē_s(1+ν_s)hε). Each frame is relaxed warm-started from the
previous one, the mismatch ramped geometrically in sub-steps of at most
``--substep``; the first starts from a seeded 1e-2 h perturbation (1.4, not
1.2: the sphere's own onset is ~1.2 ε_eq, tests/test_shell_sphere.py). Each
relaxation is Newton's (`newton_relax`, the default: a frame is converged when
its last sub-step is at force balance and stable, the lowest Hessian eigenvalue
printed) or, with ``--solver lbfgs``, ``--max-steps`` L-BFGS steps (relax's own
Cauchy test is rarely met on a sphere; the force residual is printed). Prints per
frame the measured wavelength and amplitude of the normal deflection, the
solver's iterations, force residual, folded faces and self-intersections, and renders the
relaxed skins (pyrender, plain material) into a labelled contact sheet.

Patterns to expect (Li, Jia, Cao, Feng & Gao, PRL 106:234301, 2011; Stoop et
al., Nat. Mater. 14:337, 2015): near onset hexagonal dimples on a sphere,
labyrinths of ridges further on, then folds.

    PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/shell_sphere_sequence.py
        [--frequency 40] [--ratios 1.4,2,4,8,16] [--out docs/images/shell_sphere_sequence.png]
        [--save states.npz] [--render-only states.npz]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from bench_skin import geodesic_sphere, material_for  # noqa: E402

from wither_jax.shell import _measure as ms  # noqa: E402
from wither_jax.shell._energy import ShellRest, make_foundation  # noqa: E402
from wither_jax.shell._mesh import ShellMesh  # noqa: E402
from wither_jax.shell._cholesky import CholeskyFactor  # noqa: E402
from wither_jax.shell._newton import HessianPattern, NewtonSolver, newton_relax  # noqa: E402
from wither_jax.shell._relax import relax  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
EXAGGERATE = 4.0  # the middle row's displacement factor (the wrinkles are ~1 % of R)


def measure(x, anchors, faces, material):
    th = material.theory
    h = material.thickness
    w = ms.normal_deflection(x - anchors, anchors, faces)
    cutoff = th.wavenumber / 3.0
    whp = ms.high_pass(anchors, faces, w, cutoff)
    a_rms, a_pp = ms.amplitude(whp, ms.mass_matrix(anchors, faces).diagonal())
    return dict(wavelength=ms.wavelength(anchors, faces, w, cutoff), amp_rms_h=a_rms / h, amp_pp_h=a_pp / h,
                folded=ms.folded_faces(x, anchors, faces), intersections=ms.self_intersections(x, faces))


def compute(frequency, ratios, substep, max_steps, first_steps, seed_h=1e-2, seed=0, solver="newton"):
    v, f = geodesic_sphere(frequency)
    material = material_for(0.2)  # λ = 0.2 R, h = 0.01 R
    th = material.theory
    eps_eq = th.onset_strain / (1.0 + material.skin_poisson)
    rest = ShellRest.build(ShellMesh.closed(f, len(v)), v)
    rest_scale = jnp.ones(len(f))
    d = jnp.asarray(np.random.default_rng(seed).normal(size=v.shape) * seed_h * material.thickness)
    print(f"# sphere R = 1, {len(f)} triangles ({len(v)} vertices), h = {material.thickness:g}, "
          f"Ē_s/Ē_f = {th.skin_bar / th.flesh_bar:.1f}: λ = {th.wavelength_m:.4f} (sphere estimate "
          f"{th.sphere_wavelength_m(1.0):.4f}), ε_c = {th.onset_strain:.4f}, equibiaxial ε_eq = {eps_eq:.4f}", flush=True)
    newton = solver == "newton"
    if newton:
        pattern, factor = HessianPattern(rest, len(v)), CholeskyFactor()
        last_solver, path_solver = NewtonSolver(), NewtonSolver(check_stability=False)
    print(f"| ε/ε_eq | ε | λ meas | λ meas/λ | A_rms/h | A_pp/2h | relaxations | {'Newton it.' if newton else 'L-BFGS steps'} | last | "
          "residual | λ_min/K̄ | converged | folded | self-int. | s |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:--|---:|---:|---:|")
    states, stats = [], []
    prev = None
    for r in ratios:
        target = r * eps_eq
        if prev is None:
            sub = [target]
        else:
            n = max(1, int(np.ceil(np.log(target / prev) / np.log(substep))))
            sub = list(prev * (target / prev) ** (np.arange(1, n + 1) / n))
        t = time.perf_counter()
        steps, conv = 0, True
        lowest = float("nan")
        for i, eps in enumerate(sub):
            anchors = v * (1.0 - eps)
            fo = make_foundation(rest, anchors, material=material)
            if newton:  # a frame's own state (its last sub-step) is checked for stability, as `relax_run` does
                last = i == len(sub) - 1
                d, info = newton_relax(rest, fo, material, np.asarray(d), rest_scale, pattern,
                                       last_solver if last else path_solver, factor=factor)
                n_steps, lowest = info.iterations, info.lowest_eigenvalue
                conv &= info.converged if last else info.force_residual < path_solver.force_tol
            else:
                d, info = relax(rest, fo, material, d, rest_scale, max_steps=first_steps if prev is None else max_steps)
                n_steps = int(info.steps)
                conv &= bool(info.converged)
            steps += n_steps
            if not (np.isfinite(np.asarray(d)).all() and float(info.energy) <= float(info.energy_start)):
                print(f"# WARNING at ε = {eps:.4f}: NaN or the energy rose", flush=True)
        dt = time.perf_counter() - t
        x = np.asarray(anchors + d)
        m = measure(x, np.asarray(anchors), f, material)
        row = dict(ratio=r, eps=target, cutoff_k=th.wavenumber / 3.0, steps=steps, last=n_steps, residual=float(info.force_residual),
                   lowest=lowest, converged=bool(conv), relaxations=len(sub), seconds=dt, **m)
        stats.append(row)
        states.append(x)
        print(f"| {r:g} | {target:.4f} | {m['wavelength']:.4f} | {m['wavelength'] / th.wavelength_m:.3f} | "
              f"{m['amp_rms_h']:.2f} | {m['amp_pp_h']:.2f} | {len(sub)} | {steps} | {row['last']} | "
              f"{row['residual']:.1e} | {lowest:.2g} | {'y' if conv else 'n'} | {m['folded']} | {m['intersections']} | {dt:.0f} |",
              flush=True)
        prev = target
    return v, f, states, stats


def render(vertices, faces, states, stats, out, size=400):
    """Three rows per frame: the shaded skin; the same with its displacement from the flesh × `EXAGGERATE`;
    its high-passed normal deflection (colour, ± its 99th percentile)."""
    import imageio.v3 as iio
    import pyrender
    import trimesh
    from matplotlib import colormaps

    from wither_jax.skin import Renderer, contact_sheet, frame_camera

    material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[0.72, 0.50, 0.38, 1.0], metallicFactor=0.0,
                                                  roughnessFactor=0.55)
    cmap = colormaps["RdBu_r"]
    rows, labels = [[], [], []], []
    with Renderer(size=size) as r:
        for x, s in zip(states, stats):
            anchors = np.asarray(vertices) * (1.0 - s["eps"])
            tm = trimesh.Trimesh(x, faces, process=False)
            mesh = pyrender.Mesh.from_trimesh(tm, material=material, smooth=True)
            rows[0].append(r.render([mesh], frame_camera(x, azimuth_deg=-60.0, elevation_deg=25.0, margin=1.05))[0])
            xe = anchors + EXAGGERATE * (x - anchors)
            me = pyrender.Mesh.from_trimesh(trimesh.Trimesh(xe, faces, process=False), material=material, smooth=True)
            rows[1].append(r.render([me], frame_camera(xe, azimuth_deg=-60.0, elevation_deg=25.0, margin=1.05))[0])
            w = ms.high_pass(anchors, faces, ms.normal_deflection(x - anchors, anchors, faces), s["cutoff_k"])
            scale = np.percentile(np.abs(w), 99)
            colours = (cmap(0.5 + 0.5 * np.clip(w / scale, -1, 1)) * 255).astype(np.uint8)
            tc = trimesh.Trimesh(x, faces, vertex_colors=colours, process=False)
            rows[2].append(r.render([pyrender.Mesh.from_trimesh(tc, smooth=True)],
                                    frame_camera(x, azimuth_deg=-60.0, elevation_deg=25.0, margin=1.05), flat=True)[0])
            labels.append(f"ε = {s['ratio']:g} ε_eq = {s['eps']:.3f}\nλ = {s['wavelength']:.3f}, A = {s['amp_rms_h']:.1f} h")
    sheet = contact_sheet(rows, col_labels=labels,
                          row_labels=["skin (true geometry)", f"displacement x {EXAGGERATE:g}", "normal deflection (red out)"])
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(out, sheet)
    print(f"# wrote {out}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frequency", type=int, default=40, help="geodesic sphere frequency n (20 n² triangles)")
    ap.add_argument("--ratios", default="1.4,2,4,8,16", help="mismatch per frame / equibiaxial onset")
    ap.add_argument("--substep", type=float, default=1.25, help="largest mismatch ratio between relaxations")
    ap.add_argument("--solver", choices=("newton", "lbfgs"), default="newton", help="as --skin-solver (default newton)")
    ap.add_argument("--max-steps", type=int, default=1000, help="L-BFGS steps per relaxation (sub-step)")
    ap.add_argument("--first-steps", type=int, default=2500, help="L-BFGS steps for the first frame (from the seed)")
    ap.add_argument("--seed-h", type=float, default=1e-2, help="the seed perturbation's RMS, h")
    ap.add_argument("--out", default=str(ROOT / "docs" / "images" / "shell_sphere_sequence.png"))
    ap.add_argument("--save", help="save the frames' skin positions and stats to this .npz")
    ap.add_argument("--render-only", help="render the frames saved in this .npz instead of computing")
    args = ap.parse_args()
    if args.render_only:
        z = np.load(args.render_only, allow_pickle=True)
        vertices, faces, states, stats = z["vertices"], z["faces"], list(z["states"]), list(z["stats"])
    else:
        ratios = [float(s) for s in args.ratios.split(",")]
        vertices, faces, states, stats = compute(args.frequency, ratios, args.substep, args.max_steps, args.first_steps,
                                                 args.seed_h, solver=args.solver)
        if args.save:
            np.savez(args.save, vertices=vertices, faces=faces, states=np.stack(states), stats=np.array(stats, dtype=object))
    render(vertices, faces, states, stats, args.out)


if __name__ == "__main__":
    main()
