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
Core tets target their rotated rest shape at scale 1 in both modes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._geometry import tet_volumes_from_corners
from ._params import Params
from ._polar import polar_rotation
from ._topology import FLESH, Model


def target_volumes(model: Model, params: Params, phi: Float[Array, " tets"]) -> Float[Array, " tets"]:
    """Water-implied volumes V* = V0 (1 - beta (1 - phi)) (core: V0), floored at 1e-3 V0."""
    v0 = jnp.asarray(model.rest_volume, phi.dtype)
    flesh = jnp.asarray(model.material == FLESH)
    vstar = v0 * (1.0 - params.shrinkage * (1.0 - phi))
    return jnp.where(flesh, jnp.maximum(vstar, 1e-3 * v0), v0)


def _rotated_rest(model: Model, corners, centroid, scale):
    dtype = corners.dtype
    ds = jnp.stack([corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 0]], axis=-1)
    f = ds @ jnp.asarray(model.rest_edges_inv, dtype)
    r = polar_rotation(f)
    offsets = jnp.einsum("tij,tkj->tki", r, jnp.asarray(model.rest_offsets, dtype))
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


def contract(model: Model, params: Params, positions: Float[Array, "nodes 3"], phi: Float[Array, " tets"]) -> Float[Array, "nodes 3"]:
    """New node positions after one contraction step.

    Arguments:
        model: the static `Model`.
        params: ``contraction`` and ``shrinkage`` are used.
        positions: (N, 3) current positions.
        phi: (T,) water fractions (after this step's loss and diffusion).

    Returns:
        (N, 3) positions.
    """
    corners = positions[jnp.asarray(model.tets)]
    centroid = corners.mean(axis=1)
    vstar = target_volumes(model, params, phi)
    flesh = jnp.asarray(model.material == FLESH)
    if params.contraction == "thesis":
        vol = tet_volumes_from_corners(corners)
        valid = vol > 0
        # An inverted tet proposes no shrink (the thesis skips tets that do not shrink).
        ratio = jnp.where(valid, vstar / jnp.where(valid, vol, 1.0), 1.0)
        t = jnp.cbrt(jnp.minimum(1.0, ratio))
        shrunk = centroid[:, None, :] + t[:, None, None] * (corners - centroid[:, None, :])
        if (model.material == FLESH).all():
            targets = shrunk
        else:
            rest = _rotated_rest(model, corners, centroid, jnp.ones_like(t))
            targets = jnp.where(flesh[:, None, None], shrunk, rest)
        weights = model.corner_plain_weight
    else:
        v0 = jnp.asarray(model.rest_volume, phi.dtype)
        targets = _rotated_rest(model, corners, centroid, jnp.cbrt(vstar / v0))
        weights = model.corner_volume_weight
    return segment_mean(model, targets, weights)
