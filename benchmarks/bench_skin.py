"""The skin shell's rows by Newton against L-BFGS, on the same rows in the same process.

Per size: a geodesic sphere (R = 1) of 20 n² triangles, the wavelength set to 8
mean edges, h = λ/20 (Ē_s/Ē_f = 97), the flesh's volume term on (K_b = 10 Ē_f).
Row 0 grows the pattern from a seeded 1e-3 h perturbation at twice the
sphere's estimated onset; each next row raises the mismatch by ``--increment``
of itself, warm-started from the previous row. Newton (`newton_relax`) runs
every row to its force tolerance and stability check; L-BFGS
(`relax_until_stationary`, what ``--skin-solver lbfgs`` runs) the same rows
from the same start. Per row: seconds, iterations, converged, the force
residual, the lowest Hessian eigenvalue (Newton), and the energy, wavelength
and amplitude of both, compared. Also the factorisation's memory (CHOLMOD's
factor L: its non-zeros × 12 bytes, a value and a row index each).

    .venv/bin/python benchmarks/bench_skin.py [--quick] [--sizes 32,50,100] [--rows 5] [--no-lbfgs] [--probe 100]
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from wither_jax.shell import _measure as ms  # noqa: E402
from wither_jax.shell._energy import ShellMaterial, ShellRest, hinge_corners, hinge_element, make_foundation  # noqa: E402
from wither_jax.shell._mesh import ShellMesh, geodesic_sphere  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from wither_jax.shell._cholesky import CholeskyFactor  # noqa: E402
from wither_jax.shell._newton import HessianPattern, _derivatives, hinge_hessians, newton_relax  # noqa: E402
from wither_jax.shell._relax import relax_until_stationary  # noqa: E402


def material_for(wavelength: float, h_over_lambda: float = 0.05, nu_s: float = 0.3, nu_f: float = 0.45) -> ShellMaterial:
    """A skin of thickness h = wavelength × h_over_lambda whose predicted λ is ``wavelength`` (E_f = 1)."""
    h = wavelength * h_over_lambda
    ratio = 3.0 * (1.0 / (2 * np.pi * h_over_lambda)) ** 3  # Ē_s / Ē_f
    return ShellMaterial(h, ratio * (1 - nu_s**2) / (1 - nu_f**2), nu_s, 1.0, nu_f)


def sphere_onset(material: ShellMaterial, radius: float) -> float:
    """Estimated onset of wrinkling of a skin on a sphere shrinking under it (equibiaxial), strain: the flat
    film's ε_c/(1+ν_s), raised by curvature (N_c = 2√(B(K + Ē_s h/R²)) + G against 3 B k₀²)."""
    th = material.theory
    c = 12.0 / (material.thickness**2 * th.wavenumber**4 * radius**2)
    return th.onset_strain / (1.0 + material.skin_poisson) * (2.0 * np.sqrt(1.0 + c) + 1.0) / 3.0


def _progress(what: str, t0: float, iteration: int, residual: float):
    """Every tenth Newton iteration, a line on stderr (a 200k row runs for an hour)."""
    if iteration % 10 == 0:
        print(f"# {what}: iteration {iteration}, force residual {residual:.2e}, {time.perf_counter() - t0:.0f} s",
              file=sys.stderr, flush=True)


def _pattern(d, anchors, faces, k0):
    w = ms.normal_deflection(d, anchors, faces)
    whp = ms.high_pass(anchors, faces, w, 0.3 * k0)
    return ms.wavelength(anchors, faces, w, 0.3 * k0), ms.amplitude(whp, ms.mass_matrix(anchors, faces).diagonal())[0]


def bench_size(frequency: int, rows: int, increment: float, lbfgs: bool, cap: int) -> dict:
    v, f = geodesic_sphere(frequency)
    edge = float(np.mean(np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=-1)))
    material = material_for(8.0 * edge)
    k0 = material.theory.wavenumber
    rest = ShellRest.build(ShellMesh.closed(f, len(v)), v)
    ones = jnp.ones(len(f))
    t = time.perf_counter()
    pattern, factor = HessianPattern(rest, len(v)), CholeskyFactor()
    setup_s = time.perf_counter() - t
    eps = 2.0 * sphere_onset(material, 1.0)
    d0 = np.random.default_rng(0).normal(size=v.shape) * 1e-3 * material.thickness
    d_n, d_l = d0, jnp.asarray(d0)
    out = []
    for r in range(rows):
        fo = make_foundation(rest, v * (1 - eps), material=material, bulk_modulus=10.0)
        t = time.perf_counter()
        d_n, info = newton_relax(rest, fo, material, d_n, ones, pattern, factor=factor,
                                 monitor=functools.partial(_progress, f"{len(f)} triangles, row {r}", t))
        row = {"row": r, "eps_over_onset": eps / sphere_onset(material, 1.0), "newton_s": time.perf_counter() - t,
               "newton_it": info.iterations, "newton_ok": info.converged, "newton_res": info.force_residual,
               "lowest": info.lowest_eigenvalue, "escapes": info.escapes, "newton_e": info.energy,
               "factor_s": info.factor_seconds}
        row["newton_lambda"], row["newton_amp"] = _pattern(d_n, np.asarray(fo.anchors), f, k0)
        if lbfgs:
            t = time.perf_counter()
            d_l, li, steps = relax_until_stationary(rest, fo, material, d_l, ones, max_steps=cap)
            jax.block_until_ready(d_l)
            row.update(lbfgs_s=time.perf_counter() - t, lbfgs_it=steps, lbfgs_res=float(li.force_residual),
                       lbfgs_ok=bool(li.converged) and float(li.force_residual) < 1e-3, lbfgs_e=float(li.energy))
            row["lbfgs_lambda"], row["lbfgs_amp"] = _pattern(np.asarray(d_l), np.asarray(fo.anchors), f, k0)
        out.append(row)
        eps *= 1.0 + increment
    return {"faces": len(f), "vertices": len(v), "setup_s": setup_s, "nnz": pattern.nnz, "factor_nnz": factor.nonzeros(),
            "rows": out}


def probe_size(frequency: int) -> dict:
    """One Newton iteration's parts on a size too large for whole rows here: the pattern, the
    derivatives (energy, gradient, Hessian), a factorisation with its memory, and a solve."""
    v, f = geodesic_sphere(frequency)
    edge = float(np.mean(np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=-1)))
    material = material_for(8.0 * edge)
    rest = ShellRest.build(ShellMesh.closed(f, len(v)), v)
    t = time.perf_counter()
    pattern, factor = HessianPattern(rest, len(v)), CholeskyFactor()
    out = {"faces": len(f), "unknowns": 3 * len(v), "nnz": pattern.nnz, "setup_s": time.perf_counter() - t}
    fo = make_foundation(rest, v * (1 - 2.0 * sphere_onset(material, 1.0)), material=material, bulk_modulus=10.0)
    d = jnp.asarray(np.random.default_rng(0).normal(size=v.shape) * 0.1 * material.thickness)
    args = (rest, fo, material, d, jnp.ones(len(f)), pattern.slot)
    jax.block_until_ready(_derivatives(*args, nnz=pattern.nnz))  # compiled
    t = time.perf_counter()
    _, g, data = jax.block_until_ready(_derivatives(*args, nnz=pattern.nnz))
    out["derivatives_s"] = time.perf_counter() - t
    # The hinges' Hessians two ways, same process: `jax.hessian` of each hinge's energy vmapped (until
    # 2026-12-24) and the closed-form dihedral gradient and Hessian (`hinge_hessians`).
    bending = material.theory.bending_stiffness
    corners = hinge_corners(rest, fo, d)
    by_autodiff = jax.jit(lambda c: jax.vmap(jax.hessian(hinge_element), (0, 0, 0, None))(c, rest.hinge_weight, rest.rest_angle, bending))
    closed_form = jax.jit(lambda c: hinge_hessians(c, rest.hinge_weight, rest.rest_angle, bending))
    for key, fn in (("hinge_hessian_autodiff_s", by_autodiff), ("hinge_hessian_closed_form_s", closed_form)):
        jax.block_until_ready(fn(corners))
        times = []
        for _ in range(5):
            t = time.perf_counter()
            jax.block_until_ready(fn(corners))
            times.append(time.perf_counter() - t)
        out[key] = float(np.median(times))
    a = pattern.matrix(data)
    # Shifted far enough to be positive definite (a Newton step's shift search pays the same per try).
    a = a + (1e3 * float(np.mean(np.asarray(fo.winkler * fo.vertex_area)))) * sp.identity(a.shape[0], format="csr")
    for key in ("analysis_and_factor_s", "factor_s"):  # the first analyses (ordering, symbolic), the second reuses it
        t = time.perf_counter()
        factor.factor(a)
        out[key] = time.perf_counter() - t
    t = time.perf_counter()
    factor.solve(np.asarray(g).reshape(-1))
    out["solve_s"] = time.perf_counter() - t
    out["factor_nnz"] = factor.nonzeros()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one small sphere (3k triangles), 3 rows")
    ap.add_argument("--sizes", default="32,50", help="geodesic frequencies n (20 n² triangles): 32 -> 20k, 50 -> 50k, 100 -> 200k")
    ap.add_argument("--rows", type=int, default=5)
    ap.add_argument("--increment", type=float, default=0.1, help="mismatch growth per row, of itself")
    ap.add_argument("--no-lbfgs", action="store_true", help="Newton only")
    ap.add_argument("--cap", type=int, default=3000, help="L-BFGS steps per row at most (a run's default)")
    ap.add_argument("--probe", default="", help="frequencies to time one iteration's parts on, no rows (e.g. 100: 200k)")
    args = ap.parse_args()
    for n in [int(s) for s in args.probe.split(",") if s]:
        p = probe_size(n)
        print(f"# probe {p['faces']} triangles, {p['unknowns']} unknowns: pattern {p['setup_s']:.1f} s, Hessian nnz {p['nnz']}, "
              f"derivatives {p['derivatives_s']:.2f} s, analysis + factorisation {p['analysis_and_factor_s']:.2f} s, "
              f"factorisation {p['factor_s']:.2f} s, solve {p['solve_s']:.2f} s, hinge Hessians by jax.hessian "
              f"{p['hinge_hessian_autodiff_s']:.3f} s / closed form {p['hinge_hessian_closed_form_s']:.3f} s, factor nnz {p['factor_nnz']} "
              f"({12 * p['factor_nnz'] / 2**30:.2f} GiB)", flush=True)
    if args.probe and args.sizes == ap.get_default("sizes"):
        return
    sizes = [12] if args.quick else [int(s) for s in args.sizes.split(",")]
    rows = 3 if args.quick else args.rows
    print(f"# bench_skin: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, jax {jax.__version__} "
          f"{jax.devices()[0].platform}, float64; rows +{100 * args.increment:g} % mismatch, warm-started")
    print("| triangles | row | ε/ε_c | Newton s | it | conv | λ_min/K̄ | L-BFGS s | it | conv | ΔE | Δλ | ΔA |")
    print("|---:|---:|---:|---:|---:|:-:|---:|---:|---:|:-:|---:|---:|---:|")
    for n in sizes:
        r = bench_size(n, rows, args.increment, not args.no_lbfgs, args.cap)
        for x in r["rows"]:
            line = (f"| {r['faces']} | {x['row']} | {x['eps_over_onset']:.2f} | {x['newton_s']:.2f} | {x['newton_it']} | "
                    f"{'y' if x['newton_ok'] else 'n'} | {x['lowest']:.2e} |")
            if "lbfgs_s" in x:
                line += (f" {x['lbfgs_s']:.2f} | {x['lbfgs_it']} | {'y' if x['lbfgs_ok'] else 'n'} "
                         f"(res. {x['lbfgs_res']:.1e}) | {x['lbfgs_e'] / x['newton_e'] - 1:+.2%} | "
                         f"{x['lbfgs_lambda'] / x['newton_lambda'] - 1:+.1%} | {x['lbfgs_amp'] / x['newton_amp'] - 1:+.1%} |")
            else:
                line += " | | | | | |"
            print(line, flush=True)
        print(f"# {r['faces']} triangles: pattern {r['setup_s']:.2f} s, Hessian nnz {r['nnz']} "
              f"({8 * r['nnz'] / 2**20:.0f} MiB), Cholesky factor nnz {r['factor_nnz']} ({12 * r['factor_nnz'] / 2**20:.0f} MiB "
              f"with row indices), Newton rows 1+: median {np.median([x['newton_s'] for x in r['rows'][1:]]):.2f} s, "
              f"{np.median([x['newton_it'] for x in r['rows'][1:]]):.0f} iterations", flush=True)


if __name__ == "__main__":
    main()
