"""Losses between a predicted (soft) silhouette and an observed mask."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float
from scipy import ndimage

from wither_jax import WitherInputError


def soft_target(mask: Bool[ArrayLike, "H W"], sigma: float) -> Float[np.ndarray, "H W"]:
    """The observed mask drawn as the contour rasteriser draws a silhouette (NumPy, outside jit).

    The rasteriser gives a pixel ``sigmoid(+-d^2 / sigma)``, ``d`` its distance to
    the outline. Against the binary mask that blur is a misfit of its own, and
    not a neutral one: a convex outline has more pixels just outside than just
    inside, so the least-squares optimum sits inside the truth, by an amount that
    follows the outline's curvature -- on a pear's silhouettes it moved D by -8 %
    on the truth mesh itself. Here the mask gets the same profile, ``d`` taken as
    the distance of each pixel centre to the nearest pixel centre across the mask's
    edge less half a pixel (the edge lies between them), so that the truth's
    silhouette matches it up to the mask's pixel quantisation.

    Arguments:
        mask: observed boolean mask.
        sigma: the rasteriser's sigma, squared pixels.

    Returns:
        (H, W) float array in [0, 1]: above 1/2 exactly on the mask.
    """
    from ._raster_pairs import _contour_value  # the rasteriser's own profile, cutoff included

    m = np.asarray(mask).astype(bool)
    d = outline_distance(m)
    return np.asarray(_contour_value(jnp.asarray(m), jnp.asarray(d * d), float(sigma)), np.float64)


def outline_distance(mask: Bool[ArrayLike, "H W"]) -> Float[np.ndarray, "H W"]:
    """Each pixel centre's distance (pixels) to a mask's edge: to the nearest pixel centre across
    it, less half a pixel (the edge lies between them). NumPy, outside jit."""
    m = np.asarray(mask).astype(bool)
    return np.where(m, ndimage.distance_transform_edt(m), ndimage.distance_transform_edt(~m)) - 0.5


def soft_iou_loss(pred: Float[ArrayLike, "H W"], target: Float[ArrayLike, "H W"] | Bool[ArrayLike, "H W"]) -> Float[Array, ""]:
    """`1 - sum(p t) / sum(p + t - p t)`: 0 for a perfect match, 1 for disjoint.

    Arguments:
        pred: predicted silhouette in [0, 1] (differentiable).
        target: observed mask in [0, 1] (boolean is fine).

    Returns:
        The scalar loss; 0 when both are empty.
    """
    p = jnp.asarray(pred)
    t = jnp.asarray(target, dtype=p.dtype)
    inter = jnp.sum(p * t)
    union = jnp.sum(p + t - p * t)
    ok = union > 0
    return jnp.where(ok, 1.0 - inter / jnp.where(ok, union, 1.0), 0.0)


def mask_outline(mask: Bool[ArrayLike, "H W"]) -> Bool[np.ndarray, "H W"]:
    """The mask's boundary pixels: on the mask, with a 4-neighbour off it (NumPy)."""
    m = np.asarray(mask).astype(bool)
    return m & ~ndimage.binary_erosion(m)


def boundary_distance_map(target: Bool[ArrayLike, "H W"]) -> Float[np.ndarray, "H W"]:
    """Distance to the target, outside it, normalised by the image diagonal (NumPy, call outside jit).

    Arguments:
        target: observed boolean mask (must have at least one foreground pixel).

    Returns:
        (H, W) float array: 0 inside the target, else the Euclidean distance
        (pixels) to the nearest target pixel divided by the image diagonal.
    """
    t = np.asarray(target).astype(bool)
    if t.ndim != 2:
        raise WitherInputError(f"target mask must be 2-D, got shape {t.shape}")
    if not t.any():
        raise WitherInputError("target mask is empty: no distance to its boundary")
    dist = ndimage.distance_transform_edt(~t)
    return dist / float(np.hypot(*t.shape))


def contour_loss(pred: Float[ArrayLike, "H W"], distance_map: Float[ArrayLike, "H W"]) -> Float[Array, ""]:
    """Mean of `pred * distance_map`: penalises predicted mass far outside the target.

    Unlike the IoU it still has a gradient pulling the silhouette towards a
    target it does not overlap at all.

    Arguments:
        pred: predicted silhouette in [0, 1].
        distance_map: from `boundary_distance_map(target)`.

    Returns:
        The scalar loss.
    """
    p = jnp.asarray(pred)
    return jnp.mean(p * jnp.asarray(distance_map, dtype=p.dtype))
