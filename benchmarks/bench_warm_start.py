"""Which first iterate saves the ``solve`` contraction's CG the most (issue 16).

A fit's Jacobian runs each step's linear solve once for the primal move and once
per parameter for its tangent (forward mode). This script rebuilds, for every
step of a rollout, the primal system ``A u = b`` and one tangent system
``A du = db`` (d/d rate), and counts AMG-PCG iterations (float32, the solver's
tolerance) from each candidate start ``alpha w`` (``alpha = w.b / w.Aw``, the
rule `solve_move` uses):

* cold: zero;
* previous step: the previous step's primal move (what `wither_jax.step` does);
* previous LM iterate: the same step's move (or tangent) of a rollout at the
  parameters (rate, D) * (1 + delta, 1 / (1 + delta)) -- what a warm start
  across Levenberg-Marquardt iterations would give, delta the LM step's size;
* tangent's previous step: the previous step's tangent move (tangent rows only).

    python benchmarks/bench_warm_start.py [--mesh 5k|43k] [--steps 60] [--deltas 0.1,0.01]

Constant mode, k = 1e-6/s per skin tet, D = 5e-10 m^2/s, dt = 1 day (the curve
fit's protocol, `bench_fit.py`, with the ``solve`` contraction).
"""

from __future__ import annotations

import argparse

import numpy as np

from _stepbench import machine

STARTS = ("cold", "previous step", "previous LM iterate", "tangent's previous step")


def _systems(model, params0, z, steps):
    """Per step: (b, db, move, dmove), the tangent along d/d(rate)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import wither_jax as wj
    from wither_jax import _contraction as ct
    from wither_jax import _shape_solve as ss

    def params(z):
        return eqx.tree_at(lambda q: (q.rate, q.diffusivity), params0, (params0.rate * z[0], params0.diffusivity * z[1]))

    def fields(s):
        return s.positions, s.phi, s.move_warmstart

    def with_fields(f, s):
        return eqx.tree_at(lambda q: (q.positions, q.phi, q.move_warmstart), s, f)

    def rhs(z, f, s):
        s = with_fields(f, s)
        x = s.positions
        phi = wj.step(model, params(z), s).phi  # this step's water: loss and diffusion precede the contraction
        grads = ct._gradients(model, x[jnp.asarray(model.tets)])
        scale = ct.cube_root(ct.target_volumes(model, params(z), phi) / jnp.asarray(model.rest_volume))
        return ss._system(model, x, grads, scale[:, None, None] * ct.polar_rotation(grads))[1]

    e_rate = jnp.array([1.0, 0.0], params0.dt.dtype)
    tangent_rhs = jax.jit(lambda z, f, df, s: jax.jvp(lambda z_, f_: rhs(z_, f_, s), (z, f), (e_rate, df)))
    tangent_step = jax.jit(lambda z, f, df, s: jax.jvp(lambda z_, f_: fields(wj.step(model, params(z_), with_fields(f_, s))),
                                                       (z, f), (e_rate, df)))
    s = wj.init_state(model, params(z))
    f = fields(s)
    df = jax.tree.map(jnp.zeros_like, f)
    out = []
    for _ in range(steps):
        b, db = tangent_rhs(z, f, df, s)
        f, df = tangent_step(z, f, df, s)
        s = eqx.tree_at(lambda q: q.time, with_fields(f, s), s.time + params0.dt)
        out.append((b, db, f[2], df[2]))
    return out


def count(model, steps, deltas):
    """{delta: (steps - 1, 7) iterations}: primal from 3 starts, tangent from 4."""
    import jax
    import jax.numpy as jnp

    import wither_jax as wj
    from wither_jax import _shape_solve as ss

    fruit = wj.builtin_fruits()["apple"]
    params0 = wj.make_params(model, fruit, mode="constant", contraction="solve", rate=1e-6, diffusivity=5e-10,
                             dt=86400.0, dtype="float32")
    dtype = jnp.float32
    rest = jnp.asarray(model.rest_nodes, dtype)
    matvec = ss._system(model, rest, jnp.zeros((model.n_tets, 3, 3), dtype), jnp.zeros((model.n_tets, 3, 3), dtype))[0]
    vcycle = ss._amg_vcycle(model, dtype, additive_fine=True)
    diag = jnp.ones((model.n_nodes, 3), dtype)
    rtol = ss.SHAPE_CG_RTOL[jnp.dtype(dtype)]

    @jax.jit
    def iterations(b, w):
        aw = matvec(w)
        waw = jnp.vdot(w, aw)
        alpha = jnp.where(waw > 0, jnp.vdot(w, b) / jnp.where(waw > 0, waw, 1.0), 0.0)
        return ss.pcg(matvec, b, alpha * w, diag, rtol, ss.SHAPE_CG_MAX_ITER, precond=vcycle, return_iterations=True,
                      r0=b - alpha * aw)[1]

    z = jnp.ones(2, dtype)
    here = _systems(model, params0, z, steps)
    out = {}
    for delta in deltas:
        there = _systems(model, params0, z * jnp.array([1 + delta, 1 / (1 + delta)], dtype), steps)
        rows = []
        for k in range(1, steps):
            b, db, _, _ = here[k]
            w, dw = here[k - 1][2], here[k - 1][3]
            w_lm, dw_lm = there[k][2], there[k][3]
            zero = jnp.zeros_like(b)
            rows.append([int(iterations(b, zero)), int(iterations(b, w)), int(iterations(b, w_lm)),
                         int(iterations(db, zero)), int(iterations(db, w)), int(iterations(db, dw_lm)),
                         int(iterations(db, dw))])
        out[delta] = np.array(rows)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", default="5k", help="the default apple (5k) or the 43k sphere")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--deltas", default="0.1,0.01", help="relative parameter changes between LM iterates")
    ap.add_argument("--quick", action="store_true", help="a smoke run (what `make bench` runs): 20 steps")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps = min(args.steps, 20)
    import wither_jax as wj

    if args.mesh == "5k":
        model = wj.load_default_apple()[0]
    else:
        from bench_step import _scaling_model

        model = _scaling_model(args.mesh)
    deltas = [float(d) for d in args.deltas.split(",")]
    print(f"# bench_warm_start: {model.n_tets} tets, {args.steps} steps of 1 day, solve contraction, float32, AMG-PCG")
    print(f"# machine: {machine()}")
    table = count(model, args.steps, deltas)
    print()
    print("| system | start | " + " | ".join(f"iterations, delta {d:g} (median, mean)" for d in deltas) + " |")
    print("|---|---|" + "---|" * len(deltas))
    labels = [("primal", s) for s in STARTS[:3]] + [("tangent", s) for s in STARTS]
    labels[4] = ("tangent", "previous step (primal move)")
    for j, (system, start) in enumerate(labels):
        cells = [f"{np.median(table[d][:, j]):.0f}, {table[d][:, j].mean():.1f}" for d in deltas]
        print(f"| {system} | {start} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
