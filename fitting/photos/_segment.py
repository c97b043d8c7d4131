"""Segmenting a fruit standing on the calibration board, from a calibrated, undistorted photo.

The board's pattern is black and white, not backdrop-coloured, so border statistics alone cannot
tell fruit from scene. The calibration can: the fruit stands on the board near its centre, so it
lies inside a vertical cylinder of known size above the board, and in the photo inside that
cylinder's projection. Everything outside the projection is background for certain (board,
table, backdrop); inside, colours rare in that certain background start as fruit, and GrabCut
(OpenCV's graph cut on colour mixture models) decides pixel by pixel. The mask is then
hole-filled and cut down to the one component at the board's centre (the seed).

Conventions as in `fitting.photos._calibration` (OpenCV pixels: centres at integers, v down; poses map
board-frame points into the camera). Masks are (H, W) bool arrays of the undistorted photo.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wither_jax import WitherInputError, atomic_write

from ._board import BoardSpec, _cv2
from ._calibration import Intrinsics, PhotoPose

#: Slack around the fruit's stated size, metres: how far off the board's centre the fruit may
#: stand (and how much larger than stated it may be) and still lie inside the "probably fruit"
#: cylinder.
PLACEMENT_M = 0.015
#: A segmentation is refused when fewer than this fraction of its pixels have colours that are
#: rare in the certain background (see `segment_photo`): the region found is then board or
#: backdrop, not a fruit.
MIN_DISTINCT = 0.5


#: How much `segment_photo` stretches the chroma against the lightness (see `_features`).
CHROMA_GAIN = 3.0
#: `_rim_alpha`: the rings (distance from the outline, px) whose colours are the pure fruit's and
#: the pure background's beside each rim pixel (the fruit's far enough in to lie past GrabCut's
#: overshoot, up to ~5 px on the test photos), the Gaussian window (px) averaging them, and the
#: least colour difference (RGB units of 0-255) for a pixel's coverage to be read from its colour.
RIM_FRUIT_PX = (6.0, 10.0)
RIM_BACKGROUND_PX = (1.5, 12.0)
RIM_WINDOW_PX = (3.0, 8.0)  # the fruit's, the background's (wide: a thin dark strip may lie wholly under the overshoot)
RIM_MIN_CONTRAST = 24.0
#: `_drop_background_colours`: a colour bin holding at least this fraction of the certain
#: background's pixels, and this many times more frequent there than in the fruit's core, is
#: the background's.
COMMON_BACKGROUND = 1e-3
BACKGROUND_ODDS = 10.0
#: A fruit's height is often unknown (``wither photos`` then takes it as tall as wide): when the
#: mask reaches the "probable fruit" cylinder's top rim over at least `REGROW_MIN_PX` pixels, the
#: region cut the fruit off there, and `segment_photo` segments again in a cylinder
#: `REGROW_FACTOR` times taller, at most `REGROW_TIMES` tries in all.
REGROW_MIN_PX = 3
REGROW_FACTOR = 1.5
REGROW_TIMES = 4


def _size(fruit_size_m) -> tuple[float, float]:
    size = np.atleast_1d(np.asarray(fruit_size_m, np.float64)).ravel()
    if size.size not in (1, 2) or not np.all(np.isfinite(size)) or not np.all(size > 0):
        raise WitherInputError(f"fruit_size_m must be a diameter or (diameter, height) in metres, positive, got {fruit_size_m!r}")
    return float(size[0]), float(size[-1])


def project_points(points, intrinsics: Intrinsics, pose: PhotoPose) -> np.ndarray:
    """Project board-frame points into the *undistorted* photo (K alone, no lens distortion).

    Arguments:
        points: (N, 3) board-frame points, metres.
        intrinsics: the calibrated camera (only fx, fy, cx, cy are used).
        pose: the photo's pose (X_cam = R X + t).

    Returns:
        (N, 2) pixel positions (u, v), OpenCV convention; points behind the camera get NaN.
    """
    X = np.asarray(points, np.float64) @ np.asarray(pose.rotation).T + np.asarray(pose.translation)
    z = np.where(X[:, 2] > 1e-9, X[:, 2], np.nan)
    return np.stack([intrinsics.fx * X[:, 0] / z + intrinsics.cx, intrinsics.fy * X[:, 1] / z + intrinsics.cy], axis=1)


def _cylinder_region(shape, intrinsics, pose, radius, z0, z1, centre=(0.0, 0.0)) -> np.ndarray:
    """The projection of a vertical cylinder (the convex hull of its projected rims), uint8 0/1."""
    cv2 = _cv2()
    a = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    rim = np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), np.zeros_like(a)], axis=1)
    pts = np.concatenate([rim + [0, 0, z0], rim + [0, 0, z1]])
    uv = project_points(pts, intrinsics, pose)
    region = np.zeros(shape, np.uint8)
    if np.isnan(uv).any():
        raise WitherInputError("the fruit's region lies partly behind the camera; is the pose right?")
    hull = cv2.convexHull(np.round(uv).astype(np.int32))
    cv2.fillConvexPoly(region, hull, 1)
    return region


def _rare_colours(image, bg, bins=16) -> np.ndarray:
    """(H, W) bool: pixels whose colour is rarer among the ``bg`` pixels than the colours of 95 % of
    the ``bg`` pixels are (a 16^3-bin RGB histogram of the ``bg`` pixels)."""
    q = (image.astype(np.int32) * bins) // 256
    idx = (q[..., 0] * bins + q[..., 1]) * bins + q[..., 2]
    hist = np.bincount(idx[bg].ravel(), minlength=bins ** 3).astype(np.float64)
    threshold = np.percentile(hist[idx[bg]], 5)
    return hist[idx] < threshold


def _distinct_fraction(image, fg, bg) -> float:
    """Fraction of the ``fg`` pixels with colours rare in the ``bg`` pixels (`_rare_colours`)."""
    return float(np.mean(_rare_colours(image, bg)[fg])) if fg.any() else 0.0


def segment_photo(image, intrinsics: Intrinsics, pose: PhotoPose, spec: BoardSpec, fruit_size_m, *,
                  placement_m: float = PLACEMENT_M, iterations: int = 1, refine_px: int = 3,
                  drop_background: bool = True, rim_alpha: bool = True, name: str = "photo") -> np.ndarray:
    """The fruit's mask in a calibrated, undistorted photo of it standing on the board.

    Seeds: the vertical cylinder of the fruit's diameter and height, both grown by
    ``placement_m``, standing on the board's centre, is projected into the photo; outside its
    projection is background for certain. Inside, the pixels whose colours are rare in that
    certain background (`_rare_colours`, less its thin structures: the board's anti-aliased
    edges) and the seed (the projection of a thin core of the cylinder, a quarter of the fruit's
    diameter wide, from a fifth to half its height) start as "probably fruit", the rest as
    "probably background". GrabCut (``cv2.grabCut`` with that mask, ``iterations`` rounds, on the
    region's bounding box and a band of certain background around it, in the colours of
    `_features`) labels each pixel; holes are filled and only the component that overlaps the
    seed most is kept. Then a second GrabCut round in a band of ``refine_px`` either side of that
    outline, with colour models learned from the band's surroundings alone, moves the outline to
    where the fruit's rim and the board beside it differ (on the test photos it halved the masks'
    outward bias), and the holes and components are dealt with again. Pixels whose colours are
    the certain background's and not the fruit core's are then dropped (`_drop_background_colours`:
    GrabCut's smoothness ran the mask into black squares beside the fruit's shaded side). GrabCut's outline still runs
    ~1 px wide (it gives the rim's mixed pixels to the fruit), so last each rim pixel's coverage is
    read from its colour against the pure fruit's and background's beside it (`_rim_alpha`), twice
    (tests/test_photos_pipeline.py measures both).

    A fruit taller than stated (a pear given as tall as wide) pokes out of the cylinder's top in
    low views, where everything is background for certain: the mask would be cut off there
    (benchmarks/RESULTS.md, the pear's masks). So when the mask reaches the region's edge beside
    the projection of the cylinder's top disc (`REGROW_MIN_PX` pixels or more, `_truncated_at`),
    the photo is segmented again in a cylinder `REGROW_FACTOR` times taller (the seed stays the
    stated height's), up to `REGROW_TIMES` tries; the last try's mask is returned, and the refusal
    below is judged on it (a cut-off top lies in the certain background, so its colours are not
    rare there).

    The result is refused when it is empty, misses the seed, or looks like the scene rather than
    a fruit: when fewer than `MIN_DISTINCT` of its pixels have colours rarer in the certain
    background than the colours of 95 % of that background (a fruit coloured like the board or
    the backdrop cannot be segmented this way; photograph it on a backdrop of another colour).

    Arguments:
        image: (H, W, 3) RGB uint8 photo, undistorted (`fitting.photos.undistort`) with ``intrinsics``.
        intrinsics: the calibrated camera.
        pose: the photo's pose in the board frame (`fitting.calibrate`).
        spec: the board (its frame: origin at the chessboard's centre, z up).
        fruit_size_m: the fruit's largest horizontal width, or (width, height), metres; rough is
            enough (the slack is ``placement_m``; a height too small is grown, as above).
        placement_m: how far from the board's centre the fruit may stand, metres.
        iterations: GrabCut rounds (each re-learns both colour models from the last labels; on the
            test photos more rounds let the fruit model drift towards the black squares it touches:
            one gave the best masks, tests/test_photos_pipeline.py).
        refine_px: half-width of the refining band, pixels (0: no refinement).
        drop_background: drop the mask's pixels of background colours (`_drop_background_colours`).
        rim_alpha: read the rim pixels' coverage from their colours (`_rim_alpha`); False: keep
            GrabCut's outline.
        name: what to call the photo in errors (e.g. its file name).

    Returns:
        (H, W) bool mask, True on the fruit.

    Raises:
        WitherInputError: a wrong image size or type, or a refused result (one line naming ``name``).
    """
    del spec  # the board frame is all that is used: the fruit stands at its origin
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise WitherInputError(f"{name}: expected an RGB uint8 image, got {image.dtype} of shape {image.shape}")
    if image.shape[:2] != (intrinsics.height, intrinsics.width):
        raise WitherInputError(f"{name}: {image.shape[1]}x{image.shape[0]} pixels, but the camera was calibrated at {intrinsics.width}x{intrinsics.height}")
    diameter, stated = _size(fruit_size_m)
    height = stated
    for _ in range(REGROW_TIMES):
        mask, probable, distinct = _segment_in_cylinder(image, intrinsics, pose, diameter, height, stated, placement_m,
                                                        iterations, refine_px, drop_background, rim_alpha, name)
        top = _cylinder_region(mask.shape, intrinsics, pose, diameter / 2 + placement_m, height + placement_m, height + placement_m)
        if _truncated_at(mask, probable, top) < REGROW_MIN_PX:
            break
        height *= REGROW_FACTOR  # the fruit reaches the region's top: it is taller than stated
    if distinct < MIN_DISTINCT:  # judged on the last try: a cut-off fruit's top lies in the "certain background"
        raise WitherInputError(f"{name}: no fruit found at the board's centre (only {100 * distinct:.0f} % of the region found "
                               f"differs in colour from the board and backdrop; need {100 * MIN_DISTINCT:.0f} %)")
    return mask


def _truncated_at(mask, region, part) -> int:
    """How many of ``mask``'s pixels lie on or outside the edge of ``region`` (uint8 0/1) and
    within 2 px of ``part`` (uint8 0/1): where the region cut the mask off, there."""
    cv2 = _cv2()
    near_part = cv2.dilate(part, np.ones((5, 5), np.uint8)) > 0
    edge = cv2.erode(region, np.ones((3, 3), np.uint8)) == 0
    return int(np.count_nonzero(mask & edge & near_part))


def _segment_in_cylinder(image, intrinsics, pose, diameter, height, seed_height, placement_m, iterations, refine_px,
                         drop_background, rim_alpha, name):
    """`segment_photo` in the "probable fruit" cylinder of one height (its seed from ``seed_height``,
    the stated one): ``(mask, probable, distinct)``, the full photo's bool mask, the region (uint8
    0/1) and the mask's `_distinct_fraction` against the certain background."""
    cv2 = _cv2()
    shape = image.shape[:2]
    probable = _cylinder_region(shape, intrinsics, pose, diameter / 2 + placement_m, 0.0, height + placement_m)
    seed = _cylinder_region(shape, intrinsics, pose, diameter / 8, 0.2 * seed_height, 0.5 * seed_height) & probable
    if not seed.any():
        raise WitherInputError(f"{name}: the board's centre is not in the photo; the fruit must stand on the board and be in view")

    # GrabCut on the region's bounding box plus a band of certain background (a fifth of its size).
    ys, xs = np.nonzero(probable)
    band = max(16, int(0.2 * max(np.ptp(ys), np.ptp(xs))))
    y0, y1 = max(0, ys.min() - band), min(shape[0], ys.max() + band + 1)
    x0, x1 = max(0, xs.min() - band), min(shape[1], xs.max() + band + 1)
    crop = np.ascontiguousarray(image[y0:y1, x0:x1])
    inside = probable[y0:y1, x0:x1] > 0
    if inside.all():
        raise WitherInputError(f"{name}: the fruit's region fills the photo; step back so that the board around it is in view")
    # Start: inside the region, colours rare in the certain background (and the seed) are "probably
    # fruit", the others "probably background"; GrabCut learns both colour models from that.
    # An opening drops thin rare structures (the board's anti-aliased square edges, the paper's edge).
    rare = cv2.morphologyEx(_rare_colours(crop, ~inside).astype(np.uint8), cv2.MORPH_OPEN, np.ones((5, 5), np.uint8)) > 0
    gc = np.where(inside, np.where(rare | (seed[y0:y1, x0:x1] > 0), cv2.GC_PR_FGD, cv2.GC_PR_BGD), cv2.GC_BGD).astype(np.uint8)
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    cv2.grabCut(_features(crop), gc, None, bgd, fgd, int(iterations), cv2.GC_INIT_WITH_MASK)
    fg = ((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)).astype(np.uint8)

    def pick(labels):
        """Holes filled, the seed's component; refused when that is empty."""
        picked = _fill_and_pick(labels, seed[y0:y1, x0:x1])
        if not picked.any():
            raise WitherInputError(f"{name}: no fruit found at the board's centre (the segmentation is empty there)")
        return picked

    mask = pick(fg)
    if refine_px > 0:
        mask = pick(_refine(crop, mask, int(refine_px)))
    certain_bg = gc == cv2.GC_BGD
    if drop_background:
        mask = pick(_drop_background_colours(crop, mask, certain_bg))
    if rim_alpha:
        for _ in range(2):  # the second pass reads from the first's outline, nearer the true one
            mask = pick(_rim_alpha(crop, mask))
    out = np.zeros(shape, bool)
    out[y0:y1, x0:x1] = mask
    return out, probable, _distinct_fraction(crop, mask, certain_bg)


def _refine(image, mask, r) -> np.ndarray:
    """A second GrabCut round in a band of ``r`` px either side of ``mask``'s outline: certain fruit
    inside it, certain background outside, both colour models learned from the band's
    surroundings (the fruit's rim and the board right beside it) rather than the whole region."""
    cv2 = _cv2()
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    m8 = mask.astype(np.uint8)
    gc = np.where(mask, cv2.GC_PR_FGD, cv2.GC_PR_BGD).astype(np.uint8)
    gc[cv2.erode(m8, kernel) > 0] = cv2.GC_FGD
    gc[cv2.dilate(m8, kernel) == 0] = cv2.GC_BGD
    if not (gc == cv2.GC_FGD).any():
        return mask.astype(np.uint8)  # thinner than the band: nothing to refine against
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    cv2.grabCut(_features(image), gc, None, bgd, fgd, 1, cv2.GC_INIT_WITH_MASK)
    return ((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)).astype(np.uint8)


def _drop_background_colours(image, mask, background, bins=16) -> np.ndarray:
    """``mask`` less its pixels whose colour is the certain ``background``'s and not the fruit's.

    A colour (a 16^3-bin RGB histogram) is the background's when at least `COMMON_BACKGROUND` of
    the ``background`` pixels have it and it is `BACKGROUND_ODDS` times more frequent among them
    than among the fruit's core (the mask's pixels more than ``RIM_FRUIT_PX[1]`` inside its
    outline, which a leak along the outline does not reach). GrabCut's smoothness term lets the
    mask run into a black square where the fruit's shaded side meets it; those runs have the
    square's neutral colour, the shaded rim the fruit's hue. Holes this leaves inside the fruit (a
    highlight as white as a white square) are filled again by the caller's ``pick``.

    Returns:
        (H, W) uint8 mask.
    """
    cv2 = _cv2()
    m8 = np.asarray(mask, np.uint8)
    core = cv2.distanceTransform(m8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) > RIM_FRUIT_PX[1]
    if not core.any() or not background.any():
        return m8
    q = (np.asarray(image).astype(np.int32) * bins) // 256
    idx = (q[..., 0] * bins + q[..., 1]) * bins + q[..., 2]
    p_bg = np.bincount(idx[background].ravel(), minlength=bins**3) / background.sum()
    p_fg = np.bincount(idx[core].ravel(), minlength=bins**3) / core.sum()
    is_background = (p_bg >= COMMON_BACKGROUND) & (p_bg > BACKGROUND_ODDS * p_fg)
    return (m8.astype(bool) & ~is_background[idx]).astype(np.uint8)


def _rim_alpha(image, mask) -> np.ndarray:
    """``mask`` with each pixel near its outline set by its coverage read from its colour.

    A rim pixel's colour is a mix ``c = a f + (1 - a) b`` of the fruit's ``f`` and the colour
    ``b`` of the background beside it (a camera mixes in linear light, a renderer in its output's
    values: for a gamma-encoded photo the read ``a`` is off by the curve's bend across one pixel).
    ``f`` is the mean colour of the mask's pixels `RIM_FRUIT_PX` inside the outline, in a Gaussian
    window (`RIM_WINDOW_PX`); the background beside a rim may be either of two colours (the
    board's black and white squares, or a square and the backdrop), so ``b`` is whichever of the
    two local means of the pixels `RIM_BACKGROUND_PX` outside, split at the background's median
    lightness, explains ``c`` better as a mix with ``f``. The pixel is the fruit's where
    ``a >= 1/2``: an outline unbiased at the photo's resolution, where GrabCut's runs a pixel or
    more wide. Pixels where ``|f - b|`` is under `RIM_MIN_CONTRAST` keep their label.

    Returns:
        (H, W) uint8 mask.
    """
    cv2 = _cv2()
    m8 = np.asarray(mask, np.uint8)
    d_in = cv2.distanceTransform(m8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    d_out = cv2.distanceTransform(1 - m8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    img = np.asarray(image, np.float32)

    def local_mean(ring, window):
        w = ring.astype(np.float32)
        num = cv2.GaussianBlur(img * w[..., None], (0, 0), window)
        den = cv2.GaussianBlur(w, (0, 0), window)
        return num / np.maximum(den, 1e-6)[..., None], den > 0.01

    lo, hi = RIM_FRUIT_PX
    f, seen_f = local_mean((d_in >= lo) & (d_in <= hi), RIM_WINDOW_PX[0])
    outside = (d_out >= RIM_BACKGROUND_PX[0]) & (d_out <= RIM_BACKGROUND_PX[1])
    if not outside.any():
        return m8  # no background in view to read against
    lightness = img.mean(axis=-1)
    dark = lightness <= np.median(lightness[outside])
    band = ((m8 > 0) & (d_in < lo)) | ((m8 == 0) & (d_out < RIM_BACKGROUND_PX[0]))
    best_alpha = np.zeros(m8.shape, np.float32)
    best_residual = np.full(m8.shape, np.inf, np.float32)
    for side in (outside & dark, outside & ~dark):
        b, seen_b = local_mean(side, RIM_WINDOW_PX[1])
        fb = f - b
        contrast2 = np.sum(fb * fb, axis=-1)
        alpha = np.clip(np.sum((img - b) * fb, axis=-1) / np.maximum(contrast2, 1e-6), 0.0, 1.0)
        residual = np.linalg.norm(img - (b + alpha[..., None] * fb), axis=-1)
        ok = band & seen_f & seen_b & (contrast2 >= RIM_MIN_CONTRAST**2) & (residual < best_residual)
        best_alpha[ok], best_residual[ok] = alpha[ok], residual[ok]
    read = np.isfinite(best_residual)
    out = m8.copy()
    out[read] = best_alpha[read] >= 0.5
    return out


def _features(rgb: np.ndarray) -> np.ndarray:
    """The colours GrabCut compares: CIELAB with the lightness halved and the chroma (a*, b*)
    stretched CHROMA_GAIN times about grey. The board is black and white and the backdrop plain,
    both nearly neutral, while shading changes a fruit's lightness far more than its hue: in RGB
    a fruit's shaded rim is as close to a black square as to its own lit side."""
    lab = _cv2().cvtColor(rgb, _cv2().COLOR_RGB2LAB).astype(np.float32)
    lab[..., 0] *= 0.5
    lab[..., 1:] = 128.0 + CHROMA_GAIN * (lab[..., 1:] - 128.0)
    return np.ascontiguousarray(np.clip(np.rint(lab), 0, 255).astype(np.uint8))


def _fill_and_pick(fg: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Fill the holes of ``fg`` and keep its component that overlaps ``seed`` most (empty if none)."""
    cv2 = _cv2()
    from scipy.ndimage import binary_fill_holes

    filled = binary_fill_holes(fg > 0).astype(np.uint8)
    n, labels = cv2.connectedComponents(filled, connectivity=8)
    if n <= 1:
        return np.zeros(fg.shape, bool)
    overlap = np.bincount(labels[seed > 0].ravel(), minlength=n)
    overlap[0] = 0
    if overlap.max() == 0:
        return np.zeros(fg.shape, bool)
    return labels == int(np.argmax(overlap))


def write_overlay(path, image, mask, colour=(255, 40, 200)) -> Path:
    """Write a PNG of the photo with the mask's outline drawn on it, to check a segmentation at a glance.

    The outline is 2 px wide (the mask's boundary pixels and their outer neighbours), the inside
    tinted lightly. Written to a temporary file and renamed.

    Arguments:
        path: the PNG to write (its folder is created).
        image: (H, W, 3) RGB uint8 photo (the undistorted one the mask belongs to).
        mask: (H, W) bool mask.
        colour: RGB of the outline.

    Returns:
        The path written.

    Raises:
        WitherInputError: the mask is not the image's size.
    """
    cv2 = _cv2()
    from PIL import Image

    image, mask = np.asarray(image), np.asarray(mask, bool)
    if mask.shape != image.shape[:2]:
        raise WitherInputError(f"{path}: the mask is {mask.shape[1]}x{mask.shape[0]} pixels, the photo {image.shape[1]}x{image.shape[0]}")
    m = mask.astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    edge = (cv2.dilate(m, kernel) - cv2.erode(m, kernel)) > 0
    out = image.astype(np.float32).copy()
    out[mask] = 0.85 * out[mask] + 0.15 * np.asarray(colour, np.float32)
    out[edge] = colour
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    picture = Image.fromarray(np.clip(out, 0, 255).astype(np.uint8))
    atomic_write(path, lambda p: picture.save(p, format="PNG"))
    return path
