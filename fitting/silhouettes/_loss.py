"""Losses between a predicted (soft) silhouette and an observed mask."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float
from scipy import ndimage

from wither_jax import WitherInputError


def soft_target(mask: Bool[ArrayLike, "H W"], sigma: float,
                coverage: Float[ArrayLike, "H W"] | None = None) -> Float[np.ndarray, "H W"]:
    """The observed mask drawn as the contour rasteriser draws a silhouette (NumPy, outside jit).

    The rasteriser gives a pixel ``sigmoid(+-d^2 / sigma)``, ``d`` its distance to
    the outline. Against the binary mask that blur is a misfit of its own, and
    not a neutral one: a convex outline has more pixels just outside than just
    inside, so the least-squares optimum sits inside the truth, by an amount that
    follows the outline's curvature -- on a pear's silhouettes it moved D by -8 %
    on the truth mesh itself. Here the mask gets the same profile. Without
    ``coverage``, ``d`` is taken as the distance of each pixel centre to the nearest
    pixel centre across the mask's edge less half a pixel (the edge lies between
    them), so that the truth's silhouette matches it up to the mask's pixel
    quantisation. With ``coverage`` (each pixel's covered fraction, as `fitting.photos.fit_view_coverage`
    gives), ``d`` is the distance to the sub-pixel outline that the coverage implies
    (`coverage_outline_distance`), and the quantisation is gone.

    Arguments:
        mask: observed boolean mask.
        sigma: the rasteriser's sigma, squared pixels.
        coverage: None, or (H, W) floats in [0, 1] with ``coverage > 0.5`` equal to ``mask``.

    Returns:
        (H, W) float array in [0, 1]: above 1/2 exactly on the mask.

    Raises:
        WitherInputError: a ``coverage`` of another shape, outside [0, 1], or whose ``> 0.5`` is not ``mask``.
    """
    from ._raster_pairs import CUTOFF, _contour_value  # the rasteriser's own profile, cutoff included

    m = np.asarray(mask).astype(bool)
    if coverage is None:
        d = outline_distance(m)
    else:
        c = np.asarray(coverage, np.float64)
        if c.shape != m.shape or not np.all((c >= 0) & (c <= 1)) or not np.array_equal(c > 0.5, m):
            raise WitherInputError(f"soft_target: the coverage must be the mask's shape {m.shape}, in [0, 1], "
                                   "and above 1/2 exactly on the mask")
        d = coverage_outline_distance(c, near_px=float(np.sqrt(CUTOFF * sigma)) + 1.0)  # sub-pixel out to the profile's cutoff
    return np.asarray(_contour_value(jnp.asarray(m), jnp.asarray(d * d), float(sigma)), np.float64)


def _edge_offset(gx, gy, a):
    """How far a straight edge with normal (gx, gy) (unit, towards the covered side) lies from the
    centre of a unit pixel it covers the fraction ``a`` of, along that normal (positive where the
    centre is uncovered): the inverse of a half-plane's area in a square, in closed form
    (Gustavson & Strand, "Anti-aliased Euclidean distance transform", Pattern Recognit. Lett. 32, 2011)."""
    gx, gy = np.abs(gx), np.abs(gy)
    gx, gy = np.maximum(gx, gy), np.minimum(gx, gy)
    a1 = 0.5 * gy / np.maximum(gx, 1e-12)  # the coverage where the edge leaves the pixel's corner
    corner = 0.5 * (gx + gy)
    return np.where(a < a1, corner - np.sqrt(2 * gx * gy * a),
                    np.where(a <= 1 - a1, (0.5 - a) * gx, -corner + np.sqrt(2 * gx * gy * (1 - a))))


def coverage_outline_distance(coverage: Float[ArrayLike, "H W"], near_px: float = 6.0) -> Float[np.ndarray, "H W"]:
    """Each pixel centre's distance (pixels) to the outline that a coverage image implies (NumPy).

    Where the outline crosses a pixel (its coverage strictly between 0 and 1; or, where no such pixel
    is beside it, it sits on the hard mask's edge: ``coverage > 1/2`` against a 4-neighbour), the outline is taken as a straight edge
    across that pixel: its normal from the coverage's gradient (a 3 x 3 Sobel with sqrt(2) weights,
    isotropic to first order), its offset from the pixel's coverage (`_edge_offset`). Every other
    pixel's distance is to the edge line of its nearest such pixel: exact for a straight edge, and
    on a disc's coverage the fitted radius follows the true one to 0.001 px (tests/test_soft_target.py).
    A tangent line is only the outline near it: a pixel more than ``near_px`` from the hard mask's
    edge (`outline_distance`), or whose two distances differ by more than a pixel (across a neck,
    round a corner), gets `outline_distance`'s.
    """
    c = np.clip(np.asarray(coverage, np.float64), 0.0, 1.0)
    hard = c > 0.5
    r2 = np.sqrt(2.0)
    kx = np.array([[-1.0, 0.0, 1.0], [-r2, 0.0, r2], [-1.0, 0.0, 1.0]])
    gx = ndimage.correlate(c, kx, mode="nearest")
    gy = ndimage.correlate(c, kx.T, mode="nearest")
    norm = np.hypot(gx, gy)
    partial = (c > 0) & (c < 1)
    boundary = (hard & ~ndimage.binary_erosion(hard, border_value=1)) | (~hard & ndimage.binary_dilation(hard))
    # a hard edge pixel counts only where no partly covered pixel beside it says where the outline is
    edge = partial | (boundary & ~ndimage.binary_dilation(partial, structure=np.ones((3, 3), bool)))
    edge &= norm > 1e-9
    if not edge.any():
        return outline_distance(hard)
    safe = np.where(edge, norm, 1.0)
    nx, ny = np.where(edge, gx / safe, 0.0), np.where(edge, gy / safe, 0.0)
    offset = np.where(edge, _edge_offset(nx, ny, c), 0.0)
    _, (iy, ix) = ndimage.distance_transform_edt(~edge, return_indices=True)
    yy, xx = np.mgrid[0:c.shape[0], 0:c.shape[1]]
    phi = (xx - ix) * nx[iy, ix] + (yy - iy) * ny[iy, ix] - offset[iy, ix]  # signed: positive on the covered side
    d = np.maximum(np.where(hard, phi, -phi), 1e-9)
    coarse = outline_distance(hard)
    return np.where((coarse <= near_px) & (np.abs(d - coarse) <= 1.0), d, coarse)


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
