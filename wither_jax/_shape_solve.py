"""The ``solve`` contraction: every tet's rotated, water-scaled rest shape, met
in the least-squares sense by the whole mesh at once.

The ``shape`` contraction moves each node once per step to the weighted mean of
its tets' targets. That is one Jacobi sweep of a linear system, and the sweep
carries a shrinkage at the skin only about one tet further inwards per step: how
far the mesh is from its targets after a given time then depends on how many
tets lie across the fruit (on the 7k-tet pear the volume lags the water twice as
much as on a 1k-tet one). Here the step solves for positions ``x`` minimising

    E(x) = sum_t V0_t |F_t(x) - s_t R_t|_F^2,   s_t = cbrt(V*_t / V0_t),

with R_t the polar rotation of F_t at the start of the step (one local-global
iteration of as-rigid-as-possible fitting, per time step). F_t is linear in x,
so E is the P1 finite-element Laplacian of the positions against the targets'
gradients: the minimiser converges as the mesh is refined, instead of
depending on it. Translation is fixed by keeping the centre of (rest) volume,
through a rank-one term that stiffens only the translation mode. Jacobi-PCG in
``lax.custom_linear_solve`` solves it; gradients use the implicit function
theorem.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._cg import pcg
from ._topology import Model

# The residual of a Laplacian hides smooth errors (small eigenvalues), so the
# tolerance is tight: on the 3k-tet pear, 20 steps, a relative residual of 1e-5
# left 1.6 % of the radius of position error in float32, 1e-7 leaves 4e-5
# (float64: 1e-6 -> 1e-3, 1e-8 -> 4e-11).
CG_RTOL = {jnp.dtype(jnp.float32): 1e-7, jnp.dtype(jnp.float64): 1e-10}
CG_MAX_ITER = 500


@functools.lru_cache(maxsize=8)
def _operator_constants(model: Model):
    """Rest-shape gradients dN_k (T, 4, 3), the Jacobi diagonal (N,), node volumes (N,)."""
    dm_inv = np.asarray(model.rest_edges_inv)  # F = Ds @ dm_inv, so grad N_{k+1} = row k
    grads = np.concatenate([-dm_inv.sum(axis=1, keepdims=True), dm_inv], axis=1)
    v0 = np.asarray(model.rest_volume)
    diag = np.zeros(model.n_nodes)
    np.add.at(diag, model.tets.reshape(-1), (v0[:, None] * (grads**2).sum(-1)).reshape(-1))
    node_volume = np.zeros(model.n_nodes)
    np.add.at(node_volume, model.tets.reshape(-1), np.repeat(v0 / 4.0, 4))
    return grads, diag, node_volume


def _forces(model: Model, h: Float[Array, "tets 3 3"]) -> Float[Array, "nodes 3"]:
    """sum_t H_t grad N_k scattered to the nodes: the transpose of x -> F(x), applied to per-tet H_t."""
    grads, _, _ = _operator_constants(model)
    per_corner = jnp.einsum("tij,tkj->tki", h, jnp.asarray(grads, h.dtype)).reshape(-1, 3)
    return jax.ops.segment_sum(per_corner, jnp.asarray(model.tets.reshape(-1)), num_segments=model.n_nodes)


def _stiffness_apply(model: Model, u: Float[Array, "nodes 3"]) -> Float[Array, "nodes 3"]:
    """sum_t V0_t G_t^T G_t u: `_forces` of V0 F(u), on 1-D
    columns (twelve (T,) gathers and three 1-D scatter-adds: several times
    faster on CPU than the (T, 4, 3) gather and scatter of the same sums)."""
    grads, _, _ = _operator_constants(model)
    dtype = u.dtype
    g = [[jnp.asarray(grads[:, k, j], dtype) for j in range(3)] for k in range(4)]
    v0 = jnp.asarray(model.rest_volume, dtype)
    idx = [jnp.asarray(model.tets[:, k]) for k in range(4)]
    cols = [u[:, i] for i in range(3)]
    corner = [[c[t] for t in idx] for c in cols]  # [component][corner] -> (T,)
    h = [[v0 * sum(corner[i][k] * g[k][j] for k in range(4)) for j in range(3)] for i in range(3)]
    flat_idx = jnp.asarray(model.tets.T.reshape(-1))  # corner-major, matches the concatenation below
    out = []
    for i in range(3):
        per_corner = jnp.concatenate([sum(h[i][j] * g[k][j] for j in range(3)) for k in range(4)])
        out.append(jax.ops.segment_sum(per_corner, flat_idx, num_segments=model.n_nodes))
    return jnp.stack(out, axis=-1)


def solve_shape(model: Model, positions: Float[Array, "nodes 3"], gradients: Float[Array, "tets 3 3"],
                targets: Float[Array, "tets 3 3"]) -> Float[Array, "nodes 3"]:
    """Positions whose tet gradients best match ``targets`` (rest-volume weighted).

    Arguments:
        model: the `Model`.
        positions: (N, 3) positions at the start of the step (the first iterate,
            and the centre of volume to keep).
        gradients: (T, 3, 3) deformation gradients F_t at ``positions``.
        targets: (T, 3, 3) target deformation gradients s_t R_t.

    Returns:
        (N, 3) positions minimising sum_t V0_t |F_t(x) - targets_t|^2 with the
        centre of rest volume of ``positions``.
    """
    dtype = positions.dtype
    _, diag, node_volume = _operator_constants(model)
    v0 = jnp.asarray(model.rest_volume, dtype)
    m = jnp.asarray(node_volume, dtype)
    # Stiffness of the translation mode only: c m m^T / sum(m), c ~ the mean diagonal.
    c = float(diag.mean())
    m_unit = m / jnp.sum(m)

    def matvec(u):
        return _stiffness_apply(model, u) + c * m[:, None] * (m_unit @ u)[None, :]

    precond = jnp.broadcast_to(jnp.asarray(diag, dtype)[:, None], positions.shape)

    def solve(mv, b):
        return pcg(mv, b, None, precond, CG_RTOL[jnp.dtype(dtype)], CG_MAX_ITER)

    # Solve for the move: its right-hand side is the residual at the start of the
    # step, which sums to zero per coordinate, so the solution keeps the centre.
    rhs = _forces(model, v0[:, None, None] * (targets - gradients))
    return positions + jax.lax.custom_linear_solve(matvec, rhs, solve, symmetric=True)
