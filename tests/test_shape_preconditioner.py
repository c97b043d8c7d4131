"""The `solve` contraction's preconditioner (issue 16): a smoothed-aggregation V-cycle.

The V-cycle must be a symmetric positive definite map (CG's requirement), give
the same positions as Jacobi-PCG, keep the iteration count low and nearly flat
with the mesh, and leave the implicit gradients alone.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import wither_jax as wj
from wither_jax import _shape_solve as ss
from conftest import slow_unless

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False


def _inputs(model, fruit, steps=3, warm=False):
    """(positions, F, targets) of the `solve` system of step ``steps + 1`` of skin-confined drying
    (and the previous step's move, the warm start, with ``warm``)."""
    from wither_jax import _contraction as ct

    params = wj.make_params(model, fruit, mode="constant", contraction="solve", rate=1e-5, diffusivity=5e-10, dt=3600.0,
                            dtype=jnp.float64)
    state = wj.init_state(model, params)
    step = jax.jit(lambda s: wj.step(model, params, s))
    for _ in range(steps):
        state = step(state)

    @jax.jit
    def inputs(state):
        x = state.positions
        phi = wj.step(model, params, state).phi  # the next step's water: its loss and diffusion precede the contraction
        f = ct._gradients(model, x[jnp.asarray(model.tets)])
        scale = ct.cube_root(ct.target_volumes(model, params, phi) / jnp.asarray(model.rest_volume))
        return x, f, scale[:, None, None] * ct.polar_rotation(f)

    return (*inputs(state), state.move_warmstart) if warm else inputs(state)


def test_assembled_operator_is_the_matrix_free_one(sphere_1k):
    u = jnp.asarray(np.random.default_rng(0).standard_normal((sphere_1k.n_nodes, 3)))
    a = ss._spmv(ss.solve_constants(sphere_1k).stiffness_coo, u, u.dtype)
    b = ss._stiffness_apply(sphere_1k, u)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-12 * float(jnp.abs(b).max()))


@pytest.mark.parametrize("additive_fine", [True, False])
@pytest.mark.parametrize("mesh", ["sphere_1k", "sphere_5k"])
def test_vcycle_is_symmetric_positive_definite(mesh, additive_fine, request):
    model = request.getfixturevalue(mesh)
    vcycle = jax.jit(ss._amg_vcycle(model, jnp.float64, additive_fine))
    rng = np.random.default_rng(1)
    u, v = (jnp.asarray(rng.standard_normal((model.n_nodes, 3))) for _ in range(2))
    bu, bv = vcycle(u), vcycle(v)
    assert abs(float(jnp.vdot(v, bu) - jnp.vdot(u, bv))) < 1e-10 * float(jnp.abs(jnp.vdot(v, bu)))
    for w in (u, v, jnp.ones_like(u)):  # the translation mode too
        assert float(jnp.vdot(w, vcycle(w))) > 0


# The 5k sphere in make validate; the 1k sphere (the same bounds) in make test.
@pytest.mark.parametrize("mesh", slow_unless(["sphere_1k", "sphere_5k"], {"sphere_1k"}))
def test_amg_matches_jacobi_in_fewer_iterations(mesh, request, apple_fruit):
    model = request.getfixturevalue(mesh)
    x, f, t = _inputs(model, apple_fruit)
    moved = {p: jax.jit(ss.solve_shape, static_argnums=(0, 4))(model, x, f, t, p) for p in ss.PRECONDITIONERS}
    it = {p: int(jax.jit(ss.cg_iterations, static_argnums=(0, 4))(model, x, f, t, p)) for p in ss.PRECONDITIONERS}
    move = float(jnp.abs(moved["jacobi"] - x).max())
    assert move > 0
    for p in ("amg", "amg-v"):
        assert float(jnp.abs(moved[p] - moved["jacobi"]).max()) < 1e-7 * move
    # float64, rtol 1e-10, 5k: amg-v 18 vs jacobi 106; float32 at 43k (benchmarks/RESULTS.md, "The `solve` contraction's
    # preconditioner"): amg 24, amg-v 13, jacobi 143 from the previous step's move; amg 30 from zero
    assert it["amg-v"] <= 22 and 4 * it["amg-v"] < it["jacobi"], it
    assert it["amg"] <= 36 and 2 * it["amg"] < it["jacobi"], it


def test_gradient_through_the_amg_solve(sphere_1k, apple_fruit):
    x, f, t = _inputs(sphere_1k, apple_fruit)
    tangent = jnp.asarray(np.random.default_rng(2).standard_normal(t.shape)) * 1e-2
    out = {p: jax.jit(lambda tt, dt, p=p: jax.jvp(lambda a: ss.solve_shape(sphere_1k, x, f, a, p), (tt,), (dt,))[1])(t, tangent)
           for p in ss.PRECONDITIONERS}
    scale = float(jnp.abs(out["jacobi"]).max())
    # reverse mode: the transpose solve
    g = {p: jax.jit(jax.grad(lambda tt, p=p: jnp.sum(ss.solve_shape(sphere_1k, x, f, tt, p) ** 2)))(t)
         for p in ss.PRECONDITIONERS}
    for p in ("amg", "amg-v"):
        assert float(jnp.abs(out[p] - out["jacobi"]).max()) < 1e-7 * scale
        assert float(jnp.abs(g[p] - g["jacobi"]).max()) < 1e-6 * float(jnp.abs(g["jacobi"]).max())


def test_warm_start_saves_iterations_not_accuracy(sphere_5k, apple_fruit):
    # The previous step's move as CG's first iterate (scaled by its best multiple): the
    # same move and the same derivatives, in fewer iterations.
    x, f, t, w = _inputs(sphere_5k, apple_fruit, warm=True)
    assert float(jnp.abs(w).max()) > 0, "the state carries no move"
    move = jax.jit(ss.solve_move, static_argnums=(0, 5))
    iters = jax.jit(ss.cg_iterations, static_argnums=(0, 4))
    cold, warm = move(sphere_5k, x, f, t, None, "amg"), move(sphere_5k, x, f, t, w, "amg")
    scale = float(jnp.abs(cold).max())
    assert float(jnp.abs(warm - cold).max()) < 1e-8 * scale
    n_cold, n_warm = int(iters(sphere_5k, x, f, t, "amg", None)), int(iters(sphere_5k, x, f, t, "amg", w))
    assert n_warm < n_cold, (n_warm, n_cold)
    # A start of the wrong size or sign is rescaled, so it never costs iterations.
    assert int(iters(sphere_5k, x, f, t, "amg", -30.0 * w)) == n_warm
    assert int(iters(sphere_5k, x, f, t, "amg", jnp.zeros_like(w))) == n_cold

    tangent = jnp.asarray(np.random.default_rng(3).standard_normal(t.shape)) * 1e-2
    jvp = {k: jax.jit(lambda tt, dt, ws=ws: jax.jvp(lambda a: ss.solve_move(sphere_5k, x, f, a, ws), (tt,), (dt,))[1])(t, tangent)
           for k, ws in (("cold", None), ("warm", w))}
    grad = {k: jax.jit(jax.grad(lambda tt, ws=ws: jnp.sum(ss.solve_move(sphere_5k, x, f, tt, ws) ** 2)))(t)
            for k, ws in (("cold", None), ("warm", w))}
    assert float(jnp.abs(jvp["warm"] - jvp["cold"]).max()) < 1e-7 * float(jnp.abs(jvp["cold"]).max())
    assert float(jnp.abs(grad["warm"] - grad["cold"]).max()) < 1e-6 * float(jnp.abs(grad["cold"]).max())
