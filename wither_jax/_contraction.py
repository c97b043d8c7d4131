"""Contraction of the flesh: every tet proposes a target shape, every node moves
to the mean of the targets of its tets (thesis §4.1, eq. 5; §5.5).

* ``thesis``: shrink each tet towards its centroid by t = cbrt(min(1, V*/V))
  and take the plain mean -- the thesis's algorithm, kept for reproduction. It
  shrinks from the *current* shape, so shrinkage compounds and the volume
  overshoots what the water implies.
* ``shape`` (default): the target is the tet's *rest* shape, rotated by the
  polar rotation of its deformation gradient and scaled by cbrt(V*/V0), placed
  at the current centroid; nodes take the rest-volume-weighted mean. A fixed
  point of this update has every tet at its water-implied volume.
* ``solve``: the same targets as ``shape`` (as gradients s R), met by the whole
  mesh in the least-squares sense each step (`solve_shape`): the mean of
  ``shape`` is one Jacobi sweep of that system, so ``shape`` lags the water by
  a mesh-dependent amount where ``solve`` converges under refinement.
Core tets target their rotated rest shape at scale 1 in every mode.

``shape`` or ``solve`` with ``volume_iterations`` = n > 0 follows the mean with n Jacobi
sweeps of position-based volume projection: per tet C = V(x) - V*, each corner
moves by -omega C g_k / sum_j |g_j|^2 (g_k = dV/dx_k), nodes take the same
weighted mean of their corners' moves. The mean alone cannot thin a
one-tet-thick skin at the floor against a wet interior (its targets are
similar shapes), so its volume error grows on coarse meshes; the projection
lets such tets flatten. It can invert tets where the skin collapses within a
few steps (D = 0, k = 1e-3/s), so it is off by default.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._geometry import cube_root, tet_centroids_from_corners, tet_volumes_from_corners
from ._params import Params
from ._polar import polar_rotation
from ._shape_solve import solve_move
from ._topology import FLESH, Model


def target_volumes(model: Model, params: Params, phi: Float[Array, " tets"]) -> Float[Array, " tets"]:
    """Water-implied volumes V* = V0 (1 - beta (1 - phi)) (core: V0), floored at 1e-3 V0."""
    v0 = jnp.asarray(model.rest_volume, phi.dtype)
    flesh = jnp.asarray(model.material == FLESH)
    vstar = v0 * (1.0 - params.shrinkage * (1.0 - phi))
    return jnp.where(flesh, jnp.maximum(vstar, 1e-3 * v0), v0)


def _gradients(model: Model, corners):
    """Deformation gradients F = [x1-x0, x2-x0, x3-x0] Dm^-1 from (T, 4, 3) corners."""
    ds = jnp.stack([corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 0]], axis=-1)
    return ds @ jnp.asarray(model.rest_edges_inv, corners.dtype)


def _rotated_rest(model: Model, corners, centroid, scale):
    r = polar_rotation(_gradients(model, corners))
    offsets = jnp.einsum("tij,tkj->tki", r, jnp.asarray(model.rest_offsets, corners.dtype))
    return centroid[:, None, :] + scale[:, None, None] * offsets


def segment_mean(model: Model, targets: Float[Array, "tets 4 3"], weights: np.ndarray) -> Float[Array, "nodes 3"]:
    """Weighted mean over each node's tets of the targets they give it.

    Arguments:
        model: the `Model`.
        targets: (T, 4, 3) target positions of every tet corner.
        weights: (T, 4) corner weights that sum to 1 over each node's corners.

    Returns:
        (N, 3) node positions (one scatter-add: faster on CPU than a padded gather).
    """
    data = (targets * jnp.asarray(weights, targets.dtype)[..., None]).reshape(-1, 3)
    return jax.ops.segment_sum(data, jnp.asarray(model.tets.reshape(-1)), num_segments=model.n_nodes)


# Relaxation of the volume sweeps. Over-relaxing (2) converges faster (the mean
# dilutes a skin tet's move with its neighbours' zeros) but inverts more tets.
VOLUME_RELAXATION = 1.0


def project_volumes(model: Model, positions: Float[Array, "nodes 3"], vstar: Float[Array, " tets"],
                    iterations: int, relaxation: float | None = None) -> Float[Array, "nodes 3"]:
    """Jacobi sweeps of position-based projection onto the tet volumes ``vstar``.

    Arguments:
        model: the `Model` (``corner_volume_weight`` combines the moves).
        positions: (N, 3) positions (after the shape-target mean).
        vstar: (T,) target volumes.
        iterations: number of sweeps (static).
        relaxation: omega, the fraction of each tet's linearised correction
            (default `VOLUME_RELAXATION`).

    Returns:
        (N, 3) positions.
    """
    relaxation = VOLUME_RELAXATION if relaxation is None else relaxation
    tets = [jnp.asarray(model.tets[:, k]) for k in range(4)]
    w = jnp.asarray(model.corner_volume_weight, positions.dtype)
    idx = jnp.asarray(model.tets.T.reshape(-1))  # corner-major, matches the stacks below
    wk = w.T.reshape(-1)
    for _ in range(iterations):
        # Component-wise (T,) arrays: gathers of 1-D columns are cheaper than (T, 4, 3).
        px, py, pz = positions[:, 0], positions[:, 1], positions[:, 2]
        x0, y0, z0 = px[tets[0]], py[tets[0]], pz[tets[0]]
        e = [(px[t] - x0, py[t] - y0, pz[t] - z0) for t in tets[1:]]

        def cross(a, b):
            return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

        g1, g2, g3 = cross(e[1], e[2]), cross(e[2], e[0]), cross(e[0], e[1])
        g1, g2, g3 = [tuple(c / 6.0 for c in g) for g in (g1, g2, g3)]
        g0 = tuple(-(a + b + c) for a, b, c in zip(g1, g2, g3))
        vol = e[2][0] * g3[0] + e[2][1] * g3[1] + e[2][2] * g3[2]
        gsq = sum(c * c for g in (g0, g1, g2, g3) for c in g)
        # Double where: a fully degenerate tet (zero gradient) proposes no move.
        ok = gsq > 0
        lam = jnp.where(ok, -relaxation * (vol - vstar) / jnp.where(ok, gsq, 1.0), 0.0)
        grads = (g0, g1, g2, g3)
        moves = [jnp.concatenate([lam * g[c] for g in grads]) * wk for c in range(3)]
        delta = jnp.stack([jax.ops.segment_sum(m, idx, num_segments=model.n_nodes) for m in moves], axis=-1)
        positions = positions + delta
    return positions


def contract(model: Model, params: Params, positions: Float[Array, "nodes 3"], phi: Float[Array, " tets"]) -> Float[Array, "nodes 3"]:
    """New node positions after one contraction step.

    Arguments:
        model: the static `Model`.
        params: ``contraction``, ``shrinkage`` and ``volume_iterations`` are used.
        positions: (N, 3) current positions.
        phi: (T,) water fractions (after this step's loss and diffusion).

    Returns:
        (N, 3) positions.
    """
    return contract_warm(model, params, positions, phi, None)[0]


def contract_warm(model: Model, params: Params, positions: Float[Array, "nodes 3"], phi: Float[Array, " tets"],
                  warm_start: Float[Array, "nodes 3"] | None) -> tuple[Float[Array, "nodes 3"], Float[Array, "nodes 3"]]:
    """`contract` with the ``solve`` contraction's warm start carried across steps.

    Arguments:
        model, params, positions, phi: as `contract`.
        warm_start: (N, 3) the previous step's ``solve`` move (its CG's first
            iterate, see `solve_move`), or None.

    Returns:
        (positions, move): the new positions and this step's ``solve`` move (the
        next step's warm start; zeros in the other contractions).
    """
    no_move = jnp.zeros_like(positions)
    corners = positions[jnp.asarray(model.tets)]
    centroid = tet_centroids_from_corners(corners)
    vstar = target_volumes(model, params, phi)
    flesh = jnp.asarray(model.material == FLESH)
    if params.contraction == "thesis":
        vol = tet_volumes_from_corners(corners)
        valid = vol > 0
        # An inverted tet proposes no shrink (the thesis skips tets that do not shrink).
        ratio = jnp.where(valid, vstar / jnp.where(valid, vol, 1.0), 1.0)
        t = cube_root(jnp.minimum(1.0, ratio))  # ratio > 0: V* >= 1e-3 V0
        shrunk = centroid[:, None, :] + t[:, None, None] * (corners - centroid[:, None, :])
        if (model.material == FLESH).all():
            targets = shrunk
        else:
            rest = _rotated_rest(model, corners, centroid, jnp.ones_like(t))
            targets = jnp.where(flesh[:, None, None], shrunk, rest)
        return segment_mean(model, targets, model.corner_plain_weight), no_move
    v0 = jnp.asarray(model.rest_volume, phi.dtype)
    scale = cube_root(vstar / v0)
    if params.contraction == "solve":
        f = _gradients(model, corners)
        move = solve_move(model, positions, f, scale[:, None, None] * polar_rotation(f), warm_start)
        moved = positions + move
    else:
        targets = _rotated_rest(model, corners, centroid, scale)
        moved, move = segment_mean(model, targets, model.corner_volume_weight), no_move
    if params.volume_iterations:
        moved = project_volumes(model, moved, vstar, params.volume_iterations)
    return moved, move
