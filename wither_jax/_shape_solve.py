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
through a rank-one term that stiffens only the translation mode. PCG in
``lax.custom_linear_solve`` solves it; gradients use the implicit function
theorem.

The operator depends on the rest mesh alone (the same scalar Laplacian for each
coordinate), so its preconditioner is set up once per mesh in NumPy, like the
`Model`: smoothed-aggregation algebraic multigrid (pyamg's setup; the V-cycle
of sparse matvecs runs in JAX, the hierarchy static). With Jacobi-PCG the
iteration count grows with the mesh (~120 at 43k tets); with the V-cycle it
stays nearly flat (benchmarks/RESULTS.md, "The `solve` contraction's preconditioner").
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jaxtyping import Array, Float

from ._cg import pcg
from ._topology import Model

# The residual of a Laplacian hides smooth errors (small eigenvalues), so the
# tolerance is tight: on the 3k-tet pear, 20 steps, a relative residual of 1e-5
# left 1.6 % of the radius of position error in float32, 1e-7 leaves 4e-5
# (float64: 1e-6 -> 1e-3, 1e-8 -> 4e-11).
SHAPE_CG_RTOL = {jnp.dtype(jnp.float32): 1e-7, jnp.dtype(jnp.float64): 1e-10}
SHAPE_CG_MAX_ITER = 500

# "amg" (default): smoothed-aggregation multigrid, additive at the finest level
# (damped Jacobi plus the coarse levels' V-cycle of the restricted residual, no
# fine-level matvec); "amg-v": the multiplicative V(1,1)-cycle on every level (fewer
# iterations, two fine matvecs more each); "jacobi": the diagonal.
# Measured (float32, 2 cores; benchmarks/RESULTS.md, "The `solve` contraction's preconditioner"):
# at 5k / 43k / 237k tets, from zero, "amg" 24 / 30 / 35 iterations; from the previous step's
# move (the default warm start) "amg" 19 / 24 / 28, "amg-v" 10 / 13 / 18, "jacobi" 43 / 143 / 148,
# and "amg" the fastest step on every mesh (43k: 2.82x a `shape` step, 3.42x from zero).
PRECONDITIONERS = ("amg", "amg-v", "jacobi")
PRECONDITIONER = "amg"
# CG's operator: the assembled Laplacian (`_coo`, a gather and a sorted segment sum: ~2x
# faster on CPU than `_stiffness_apply`'s per-tet gathers and scatter-adds), or matrix-free.
ASSEMBLED = True
# The hierarchy stops at this many coarse nodes (solved exactly, by a dense inverse). At
# 43k tets (8346 nodes) 1000 leaves one level of 434 aggregates, whose dense solve measured
# faster than the V-cycle of two more levels that 300 gave (a step 40 against 63 ms, float32,
# the same 29-30 CG iterations); a dense inverse of <= 1000 nodes takes at most 8 MB.
AMG_MAX_COARSE = 1000


def _coo(a: sp.sparray | sp.spmatrix):
    """A sparse matrix as (rows, cols, values, n_rows), rows sorted, for `_spmv`.

    On XLA's CPU backend a gather of the entries' columns and a segment sum over
    sorted rows measured ~2x faster than padded rows (ELLPACK, whose reduction
    over the row's slots XLA does not fuse well; 43k-tet Laplacian: 0.6 against
    1.2 ms) and than per-tet scatters.
    """
    a = sp.csr_matrix(a)
    a.sum_duplicates()  # canonical CSR: rows in order, columns sorted within each
    a.eliminate_zeros()
    rows = np.repeat(np.arange(a.shape[0], dtype=np.int32), np.diff(a.indptr))
    return rows, a.indices.astype(np.int32), a.data.astype(np.float64), int(a.shape[0])


class SolveConstants:
    """The ``solve`` contraction's constants of one rest mesh, in NumPy float64.

    Built once per `Model` (`solve_constants`: made on first use and kept on the
    instance); the AMG hierarchy, the costly part, is set up only when a
    multigrid preconditioner first asks for it.

    Arguments:
        model: the `Model`.

    Attributes:
        grads: (T, 4, 3) rest-shape gradients grad N_k of each tet's corners.
        diag: (N,) the Laplacian's diagonal (the Jacobi preconditioner).
        node_volume: (N,) a quarter of the rest volume of every tet at each node.
        translation: c, the stiffness of the translation term ``c m m^T / sum(m)``
            (m = ``node_volume``): the mean of ``diag``.
        stiffness: (N, N) the scalar P1 Laplacian ``sum_t V0_t grad N_a . grad N_b``,
            SciPy CSR.
        stiffness_coo: ``stiffness`` as `_coo` entries, for `_spmv`.
    """

    def __init__(self, model: Model):
        dm_inv = np.asarray(model.rest_edges_inv)  # F = Ds @ dm_inv, so grad N_{k+1} = row k
        grads = np.concatenate([-dm_inv.sum(axis=1, keepdims=True), dm_inv], axis=1)
        v0 = np.asarray(model.rest_volume)
        tets = np.asarray(model.tets)
        n = model.n_nodes
        ke = v0[:, None, None] * np.einsum("tkj,tlj->tkl", grads, grads)
        rows = np.broadcast_to(tets[:, :, None], ke.shape)
        cols = np.broadcast_to(tets[:, None, :], ke.shape)
        a = sp.coo_matrix((ke.ravel(), (rows.ravel(), cols.ravel())), shape=(n, n)).tocsr()
        a.sum_duplicates()
        a.sort_indices()
        self.grads = grads
        self.diag = np.bincount(tets.ravel(), weights=(v0[:, None] * (grads**2).sum(-1)).ravel(), minlength=n)
        self.node_volume = np.bincount(tets.ravel(), weights=np.repeat(v0 / 4.0, 4), minlength=n)
        self.translation = float(self.diag.mean())
        self.stiffness = a
        self.stiffness_coo = _coo(a)
        for value in (self.grads, self.diag, self.node_volume):
            value.setflags(write=False)

    @functools.cached_property
    def amg(self):
        """The smoothed-aggregation hierarchy of the full operator (Laplacian + translation term).

        Set up on first use with pyamg (constant near-null space, standard
        aggregation, Jacobi-smoothed prolongators) on the scalar Laplacian; the
        rank-one translation term is carried to every level exactly (``q_l = P_l^T
        q_{l-1}``: the hierarchy is the Galerkin one of the whole operator), which
        also makes the coarsest matrix non-singular.

        Returns:
            ``(levels, coarse_inverse, (c, sum(m)))``: per level but the last, a
            dict of the level's operator ``A`` and prolongator ``P`` / restriction
            ``R`` (`_coo` matrices), the smoother's inverse diagonal
            times its weight ``wdinv`` and the translation vector ``q``; and the
            coarsest operator's dense inverse. All NumPy float64.
        """
        import pyamg

        laplacian, c, m = self.stiffness, self.translation, self.node_volume
        total = float(m.sum())
        # pyamg estimates spectral radii (its prolongator smoothing's and the weights
        # below) by Lanczos from np.random's global state: seeded here, so that one mesh
        # always gets the same hierarchy (and a fit the same numbers), and restored.
        rng_state = np.random.get_state()
        np.random.seed(0)
        try:
            ml = pyamg.smoothed_aggregation_solver(laplacian, B=np.ones((laplacian.shape[0], 1)),
                                                   max_coarse=AMG_MAX_COARSE, keep=False)
            levels, q = [], m.copy()
            for lvl in ml.levels[:-1]:
                a = sp.csr_matrix(lvl.A)
                d = a.diagonal() + c * q * q / total
                # Damped Jacobi, weight 4 / (3 rho(D^-1 A)): the standard smoothed-aggregation choice.
                rho = pyamg.util.linalg.approximate_spectral_radius(sp.diags(1.0 / d) @ a)
                levels.append(dict(A=_coo(a), P=_coo(lvl.P), R=_coo(sp.csr_matrix(lvl.P).T),
                                   wdinv=(4.0 / (3.0 * rho)) / d, q=q))
                q = sp.csr_matrix(lvl.P).T @ q
        finally:
            np.random.set_state(rng_state)
        coarse = np.asarray(sp.csr_matrix(ml.levels[-1].A).toarray()) + c * np.outer(q, q) / total
        inv = np.linalg.inv(coarse)
        return levels, 0.5 * (inv + inv.T), (c, total)


def solve_constants(model: Model) -> SolveConstants:
    """The `SolveConstants` of ``model``: built on first use, then kept on the instance.

    Not built by `Model.from_arrays` (which stays cheap for models that never use
    ``solve``); kept outside the model's fields, so they take no part in its digest,
    equality, hash or pickle.
    """
    constants = model.__dict__.get("_solve_constants")
    if constants is None:
        constants = SolveConstants(model)
        object.__setattr__(model, "_solve_constants", constants)  # a cache, not a field: Model stays frozen
    return constants


def _spmv(matrix, x, dtype):
    """``A @ x`` for a `_coo` matrix and (n, 3) ``x``."""
    rows, cols, vals, n_rows = matrix
    products = jnp.asarray(vals, dtype)[:, None] * x[jnp.asarray(cols)]
    return jax.ops.segment_sum(products, jnp.asarray(rows), num_segments=n_rows, indices_are_sorted=True)


def _amg_vcycle(model: Model, dtype, additive_fine: bool = False):
    """The V(1,1)-cycle (damped Jacobi before and after, exact coarsest solve) as a function of (N, 3) residuals.

    With ``additive_fine`` the finest level is additive instead: ``W r + P V(R r)``
    (``W`` the damped inverse diagonal, ``V`` the cycle of the coarser levels),
    symmetric positive definite as well, and with no operator application on the
    finest level.
    """
    levels, coarse_inv, (c, total) = solve_constants(model).amg

    def apply(level, x):
        lv = levels[level]
        q = jnp.asarray(lv["q"], dtype)
        return _spmv(lv["A"], x, dtype) + (c / total) * q[:, None] * (q @ x)[None, :]

    def cycle(level, r):
        if level == len(levels):
            return jnp.asarray(coarse_inv, dtype) @ r
        w = jnp.asarray(levels[level]["wdinv"], dtype)[:, None]
        if additive_fine and level == 0:
            return w * r + _spmv(levels[0]["P"], cycle(1, _spmv(levels[0]["R"], r, dtype)), dtype)
        x = w * r
        x = x + _spmv(levels[level]["P"], cycle(level + 1, _spmv(levels[level]["R"], r - apply(level, x), dtype)), dtype)
        return x + w * (r - apply(level, x))

    return lambda r: cycle(0, r)


def _forces(model: Model, h: Float[Array, "tets 3 3"]) -> Float[Array, "nodes 3"]:
    """sum_t H_t grad N_k scattered to the nodes: the transpose of x -> F(x), applied to per-tet H_t."""
    grads = solve_constants(model).grads
    per_corner = jnp.einsum("tij,tkj->tki", h, jnp.asarray(grads, h.dtype)).reshape(-1, 3)
    return jax.ops.segment_sum(per_corner, jnp.asarray(model.tets.reshape(-1)), num_segments=model.n_nodes)


def _stiffness_apply(model: Model, u: Float[Array, "nodes 3"]) -> Float[Array, "nodes 3"]:
    """sum_t V0_t G_t^T G_t u: `_forces` of V0 F(u), on 1-D
    columns (twelve (T,) gathers and three 1-D scatter-adds: several times
    faster on CPU than the (T, 4, 3) gather and scatter of the same sums)."""
    grads = solve_constants(model).grads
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


def _linear_solver(model: Model, dtype, preconditioner: str | None = None, return_iterations: bool = False,
                   warm_start=None):
    """``solve(matvec, b)`` for `lax.custom_linear_solve`: PCG with the named preconditioner.

    With ``warm_start`` (a move w shaped like ``b``), CG starts from the multiple
    ``alpha w`` closest to the solution in the operator's norm,
    ``alpha = w.b / w.Aw`` (zero when ``w`` is): never a worse start than zero,
    linear in ``b`` (so the same rule serves the tangent and transpose solves,
    whose right-hand sides are not the primal's), and one extra operator
    application. `lax.custom_linear_solve` differentiates through ``matvec`` and
    ``b`` only: the start changes the iterations, not the solution or its gradients.
    """
    preconditioner = PRECONDITIONER if preconditioner is None else preconditioner
    if preconditioner not in PRECONDITIONERS:
        raise ValueError(f"unknown preconditioner {preconditioner!r}; choose one of {PRECONDITIONERS}")
    d = jnp.broadcast_to(jnp.asarray(solve_constants(model).diag, dtype)[:, None], (model.n_nodes, 3))
    vcycle = None if preconditioner == "jacobi" else _amg_vcycle(model, dtype, additive_fine=preconditioner == "amg")
    rtol = SHAPE_CG_RTOL[jnp.dtype(dtype)]

    def solve(mv, b):
        if warm_start is None:
            return pcg(mv, b, None, d, rtol, SHAPE_CG_MAX_ITER, precond=vcycle, return_iterations=return_iterations)
        w = jax.lax.stop_gradient(warm_start)
        aw = mv(w)
        waw = jnp.vdot(w, aw)
        alpha = jnp.where(waw > 0, jnp.vdot(w, b) / jnp.where(waw > 0, waw, 1.0), 0.0)
        return pcg(mv, b, alpha * w, d, rtol, SHAPE_CG_MAX_ITER, precond=vcycle, return_iterations=return_iterations,
                   r0=b - alpha * aw)

    return solve


def solve_move(model: Model, positions: Float[Array, "nodes 3"], gradients: Float[Array, "tets 3 3"],
               targets: Float[Array, "tets 3 3"], warm_start: Float[Array, "nodes 3"] | None = None,
               preconditioner: str | None = None) -> Float[Array, "nodes 3"]:
    """The move ``u`` of `solve_shape` (new positions ``positions + u``).

    Arguments:
        model, positions, gradients, targets, preconditioner: as `solve_shape`.
        warm_start: optional (N, 3) guess of the move, e.g. the previous step's
            (`wither_jax.State.move_warmstart`): fewer CG iterations, the same solution.

    Returns:
        (N, 3) the move.
    """
    matvec, rhs = _system(model, positions, gradients, targets)
    solve = _linear_solver(model, positions.dtype, preconditioner, warm_start=warm_start)
    return jax.lax.custom_linear_solve(matvec, rhs, solve, symmetric=True)


def solve_shape(model: Model, positions: Float[Array, "nodes 3"], gradients: Float[Array, "tets 3 3"],
                targets: Float[Array, "tets 3 3"], preconditioner: str | None = None) -> Float[Array, "nodes 3"]:
    """Positions whose tet gradients best match ``targets`` (rest-volume weighted).

    Arguments:
        model: the `Model`.
        positions: (N, 3) positions at the start of the step (the centre of
            volume to keep).
        gradients: (T, 3, 3) deformation gradients F_t at ``positions``.
        targets: (T, 3, 3) target deformation gradients s_t R_t.
        preconditioner: one of `PRECONDITIONERS` (default `PRECONDITIONER`).

    Returns:
        (N, 3) positions minimising sum_t V0_t |F_t(x) - targets_t|^2 with the
        centre of rest volume of ``positions``.
    """
    return positions + solve_move(model, positions, gradients, targets, preconditioner=preconditioner)


def _system(model: Model, positions, gradients, targets):
    """(matvec, rhs) of the step's move."""
    dtype = positions.dtype
    constants = solve_constants(model)
    v0 = jnp.asarray(model.rest_volume, dtype)
    m = jnp.asarray(constants.node_volume, dtype)
    # Stiffness of the translation mode only: c m m^T / sum(m), c ~ the mean diagonal.
    c = constants.translation
    m_unit = m / jnp.sum(m)

    if ASSEMBLED:
        coo = constants.stiffness_coo
        stiffness = lambda u: _spmv(coo, u, dtype)  # noqa: E731
    else:
        stiffness = lambda u: _stiffness_apply(model, u)  # noqa: E731

    def matvec(u):
        return stiffness(u) + c * m[:, None] * (m_unit @ u)[None, :]

    # Solve for the move: its right-hand side is the residual at the start of the
    # step, which sums to zero per coordinate, so the solution keeps the centre.
    rhs = _forces(model, v0[:, None, None] * (targets - gradients))
    return matvec, rhs


def cg_iterations(model: Model, positions, gradients, targets, preconditioner: str | None = None, warm_start=None):
    """The PCG iterations `solve_move` takes for these arguments (for benchmarks and tests)."""
    matvec, rhs = _system(model, positions, gradients, targets)
    return _linear_solver(model, positions.dtype, preconditioner, return_iterations=True, warm_start=warm_start)(matvec, rhs)[1]
