"""Experiment (issue 5): would a reduction-free Chebyshev iteration beat Jacobi-PCG
for the diffusion solve of a step on XLA's CPU backend?

CG spends three reductions of a 43k-vector per iteration, each a kernel of its own
on CPU; Chebyshev's iteration has none (only the matvec and vector updates), but
needs bounds on the spectrum of D^-1 A and converges at the bound's rate, not at
the spectrum's. For backward Euler on the tet-neighbour graph, A = diag(V0) + dt D L
with Jacobi D = diag(V0) + dt D G: Gershgorin puts every eigenvalue of D^-1 A in
[1 - rho, 1 + rho] with rho = max_e (sum_f c_ef) / D_e (safe); a power iteration
gives the spectral radius of D^-1 C itself (tighter, but an estimate from below,
so not safe). For each interval the script finds the fewest Chebyshev iterations
that reach the residual CG stops at, and times both (same backward-Euler system
as ``wither_jax._diffusion``: the 43k sphere, D = 5e-10, dt = 3600 s, float32,
warm start from phi).

    python benchmarks/bench_diffusion_solver.py [--reps 30]
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from _stepbench import DT, D, machine, median_ms, sphere, time_call

import wither_jax as wj
from wither_jax._cg import pcg
from wither_jax._diffusion import DIFFUSION_CG_MAX_ITER, DIFFUSION_CG_RTOL, backward_euler_system


def chebyshev(matvec, b, x0, diag, rho, n):
    """n Chebyshev iterations for D^-1 A with spectrum in [1 - rho, 1 + rho] (Saad, Alg. 12.1)."""
    inv = 1.0 / diag
    r = b - matvec(x0)
    d = r * inv

    def body(_, carry):
        x, r, d, rk = carry
        x = x + d
        r = r - matvec(d)
        rk1 = 1.0 / (2.0 / rho - rk)
        return x, r, rk1 * rk * d + (2.0 * rk1 / rho) * (r * inv), rk1

    return jax.lax.fori_loop(0, n, body, (x0, r, d, jnp.asarray(rho, b.dtype)))[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--quick", action="store_true", help="a smoke run (what `make bench` runs): 5 repetitions")
    a = ap.parse_args(argv)
    if a.quick:
        a.reps = min(a.reps, 5)
    model = wj.Model.from_arrays(*sphere("43k"))
    f32 = jnp.float32
    v0, diag, matvec = backward_euler_system(model, D, DT, f32)
    phi = jnp.asarray(0.8 + 0.1 * np.random.default_rng(0).random(model.n_tets), f32)
    b = v0 * phi
    relres = jax.jit(lambda x: jnp.linalg.norm(b - matvec(x)) / jnp.linalg.norm(b))

    cg = jax.jit(lambda b, n=DIFFUSION_CG_MAX_ITER: pcg(matvec, b, b / v0, diag, DIFFUSION_CG_RTOL[jnp.dtype(f32)], n), static_argnums=1)
    goal = float(relres(cg(b)))
    cg_iters = next(n for n in range(1, DIFFUSION_CG_MAX_ITER + 1) if float(relres(cg(b, n))) <= goal)

    c64 = np.asarray(DT * D * model.neighbor_geometry, np.float64)
    d64 = np.asarray(diag, np.float64)
    rho_gersh = float(np.max(c64.sum(1) / d64))
    x = np.random.default_rng(1).random(model.n_tets)
    for _ in range(500):
        y = (c64 * x[np.asarray(model.neighbors)]).sum(1) / d64
        rho_power = float(np.linalg.norm(y) / np.linalg.norm(x))
        x = y / np.linalg.norm(y)

    def run(fn):
        fn().block_until_ready()
        return median_ms([time_call(lambda: fn().block_until_ready()) for _ in range(a.reps)])

    print(f"# {model.n_tets} tets, float32, D={D:g}, dt={DT:g} s; CG stops at relative residual {goal:.2e}")
    print(f"# machine: {machine()}")
    rows = [("Jacobi-PCG (stops by its residual)", "-", str(cg_iters), run(lambda: cg(b)))]
    for name, rho in (("Gershgorin (safe)", rho_gersh), ("power iteration x1.01 (estimate)", 1.01 * rho_power)):
        cheb = jax.jit(lambda b, n, rho=rho: chebyshev(matvec, b, b / v0, diag, rho, n), static_argnums=1)
        n = next(n for n in range(5, 200) if float(relres(cheb(b, n))) <= goal)
        rows.append((f"Chebyshev, {name}", f"{rho:.4f}", str(n), run(lambda: cheb(b, n))))
    print("\n| solver | rho | iterations | ms/solve |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.2f} |")


if __name__ == "__main__":
    main()
