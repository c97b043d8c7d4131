"""A fruit's rest mesh from calibrated masks: the visual hull (space carving), in metres.

A point above the board belongs to the visual hull when it projects inside the fruit's mask in
every photo. The hull is the largest shape consistent with the silhouettes, so it is always at
least the fruit, and more:

* It cannot see concavities that no silhouette shows: an apple's stem cavity and calyx basin, a
  dent, the dimple at the top of a tomato are filled in (a silhouette is the outline of the
  *shadow* of the shape; a hollow is hidden behind its own rim from every side).
* With finitely many views it is the intersection of finitely many cones, so it keeps wedges
  between them that no camera carved away, most where views are sparse.
* The cameras look from above the board: near the board, the hollow between the fruit's
  underside and the paper is seen by none of them, so the hull stands on a flat foot there.

How much each costs is measured on the test fruits in tests/test_photos_pipeline.py.

Each mask gives a signed distance to its outline (pixels, inside positive), sampled bilinearly at
the projected voxel centres and turned into metres at the voxel's depth (x Z / f); the hull's
field is the minimum over the views and the board plane (z >= 0), so marching cubes
(scikit-image) puts the surface between voxels where the outlines are, not on the voxel grid.
Resolution is then not what limits it (measured: the unsmoothed volume moved by 0.05 % between
1.3 and 0.7 mm voxels on a 75 mm apple). Then Taubin smoothing (trimesh; unlike Laplacian
smoothing it does not shrink smooth parts): it rounds the creases where the cones meet, taking
0.25-0.8 % of the volume off (the more, the coarser the voxels).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wither_jax import WitherInputError

from ._calibration import Intrinsics, PhotoPose

#: Fewest views from which `visual_hull` carves (fewer leave the cones' wedges large).
MIN_VIEWS = 6


def _signed_distance(mask: np.ndarray) -> np.ndarray:
    """Signed distance to the mask's outline, pixels, positive inside: the outline lies halfway
    between an inside and an outside pixel centre."""
    import cv2

    m = mask.astype(np.uint8)
    inside = cv2.distanceTransform(m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    outside = cv2.distanceTransform(1 - m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.where(m > 0, inside - 0.5, 0.5 - outside).astype(np.float32)


def _field(points, views) -> np.ndarray:
    """Min over views of the signed distance (metres, at each point's depth) to the silhouette cones."""
    from scipy.ndimage import map_coordinates

    field = points[:, 2].copy()  # the board plane: z >= 0
    for sd, intr, pose in views:
        X = points @ pose.rotation.T + pose.translation
        z = np.maximum(X[:, 2], 1e-6)
        u = intr.fx * X[:, 0] / z + intr.cx
        v = intr.fy * X[:, 1] / z + intr.cy
        d = map_coordinates(sd, [v, u], order=1, mode="constant", cval=-1e3)
        field = np.minimum(field, d * z / intr.fx)
    return field


def _grid(lo, hi, step):
    axes = [np.arange(lo[i], hi[i] + 0.5 * step, step) for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    return axes, pts.reshape(-1, 3)


def visual_hull(masks, intrinsics: Intrinsics, poses: Sequence[PhotoPose], *, voxel_m: float | None = None, region_m: float = 0.25,
                smoothing_iterations: int = 10, names=None):
    """Carve the visual hull of a fruit standing on the board from ≥ `MIN_VIEWS` calibrated masks.

    A coarse carving (4 mm voxels) of a ``region_m`` wide box above the board's centre finds the
    fruit; a fine one over its bounding box (plus two coarse voxels) gives the surface. See the
    module docstring for what a visual hull cannot see.

    Arguments:
        masks: (H, W) bool masks of the *undistorted* photos (`fitting.segment_photo`), one per view.
        intrinsics: the calibrated camera (fx, fy, cx, cy; the masks are undistorted).
        poses: one `PhotoPose` per mask (board frame: origin at the chessboard's centre, z up, metres).
        voxel_m: the fine grid's spacing, metres; default a 60th of the hull's largest extent.
        region_m: width and height of the box searched for the fruit, metres.
        smoothing_iterations: Taubin smoothing passes (0: none).
        names: what to call the masks in errors (e.g. photo files); default ``mask 0``, ``mask 1``, ...

    Returns:
        A watertight ``trimesh.Trimesh`` in the board frame, metres, outward normals (ready for
        ``wither_jax.load_model`` after ``export``).

    Raises:
        WitherInputError: fewer than `MIN_VIEWS` masks, masks and poses of different counts or
            sizes, an empty mask or one touching the image border (the fruit is cut off), or an
            empty hull (the masks disagree: wrong poses?).
    """
    import trimesh
    from skimage.measure import marching_cubes

    masks = [np.asarray(m, bool) for m in masks]
    poses = list(poses)
    names = [f"mask {k}" for k in range(len(masks))] if names is None else [str(n) for n in names]
    if len(masks) < MIN_VIEWS:
        raise WitherInputError(f"{len(masks)} view(s) given; a visual hull needs at least {MIN_VIEWS} masks from around the fruit")
    if len(poses) != len(masks) or len(names) != len(masks):
        raise WitherInputError(f"{len(masks)} masks but {len(poses)} poses and {len(names)} names")
    for m, name in zip(masks, names):
        if m.shape != (intrinsics.height, intrinsics.width):
            raise WitherInputError(f"{name}: {m.shape[1]}x{m.shape[0]} pixels, but the camera was calibrated at {intrinsics.width}x{intrinsics.height}")
        if not m.any():
            raise WitherInputError(f"{name}: the mask is empty")
        if m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any():
            raise WitherInputError(f"{name}: the mask touches the image border (the fruit is cut off); every view must show all of it")
    views = [(_signed_distance(m), intrinsics, p) for m, p in zip(masks, poses)]

    coarse = 0.004
    half = region_m / 2
    _, pts = _grid((-half, -half, 0.0), (half, half, region_m), coarse)
    inside = pts[_field(pts, views) > 0]
    if len(inside) == 0:
        raise WitherInputError(f"the {len(masks)} masks share no point above the board: the visual hull is empty (are the poses those of these photos?)")
    lo, hi = inside.min(axis=0) - 2 * coarse, inside.max(axis=0) + 2 * coarse
    lo[2] = max(lo[2], -coarse)
    if voxel_m is None:
        voxel_m = float((hi - lo).max()) / 60
    if not (np.isfinite(voxel_m) and voxel_m > 0):
        raise WitherInputError(f"voxel_m must be a positive number of metres, got {voxel_m!r}")
    axes, pts = _grid(lo, hi, voxel_m)
    shape = tuple(len(a) for a in axes)
    field = _field(pts, views).reshape(shape)
    field = np.pad(field, 1, constant_values=-1.0)  # closed at the grid's faces
    verts, faces, _, _ = marching_cubes(field, level=0.0, spacing=(voxel_m,) * 3)
    verts += lo - voxel_m
    mesh = trimesh.Trimesh(verts, faces, process=True)
    parts = mesh.split(only_watertight=False)
    if len(parts) > 1:  # keep the fruit, drop specks the masks' noise left
        mesh = max(parts, key=lambda p: abs(p.volume))
    if mesh.volume < 0:
        mesh.invert()
    if smoothing_iterations > 0:
        trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=-0.53, iterations=int(smoothing_iterations))
    if not mesh.is_watertight:
        raise WitherInputError("the carved surface is not watertight (an unexpected marching-cubes result); try another voxel_m")
    return mesh
