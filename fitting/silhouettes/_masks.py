"""Photos of a fruit against a plain background -> boolean silhouette masks."""

from __future__ import annotations

import os
from pathlib import Path

import imageio.v3 as iio
import numpy as np
from jaxtyping import Bool, Shaped
from scipy import ndimage
from skimage import color, filters, morphology

from wither_jax import WitherInputError

from ._camera import Camera, camera_from_description, orbit_cameras
from ._manifest import check_mask, write_manifest, write_mask


def _as_rgb_float(image) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise WitherInputError(f"photo must be (H, W), (H, W, 3) or (H, W, 4), got shape {a.shape}")
    a = a[..., :3]
    if a.dtype.kind in "ui":
        a = a.astype(float) / float(np.iinfo(a.dtype).max)
    elif a.dtype.kind == "f":
        a = a.astype(float)
        if not np.all(np.isfinite(a)) or a.min() < 0 or a.max() > 1:
            raise WitherInputError("a float photo must have finite values in [0, 1]")
    else:
        raise WitherInputError(f"unsupported photo dtype {a.dtype}")
    if min(a.shape[:2]) < 8:
        raise WitherInputError(f"photo is too small ({a.shape[1]}x{a.shape[0]})")
    return a


def _border(a: np.ndarray, width: int) -> np.ndarray:
    return np.concatenate([a[:width].reshape(-1, a.shape[-1]), a[-width:].reshape(-1, a.shape[-1]),
                           a[:, :width].reshape(-1, a.shape[-1]), a[:, -width:].reshape(-1, a.shape[-1])])


def _otsu_split(score: np.ndarray) -> np.ndarray:
    if np.ptp(score) <= 1e-12:
        return np.zeros(score.shape, bool)
    return score > filters.threshold_otsu(score)


def photo_to_mask(
    image: Shaped[np.ndarray, "H W *C"],
    *,
    method: str = "auto",
    background=None,
    smooth_px: float = 1.0,
) -> Bool[np.ndarray, "H W"]:
    """Segment the (single) object of a photo taken against a plain background.

    Arguments:
        image: (H, W[, 3|4]) photo, integer or float in [0, 1]; the object must
            not touch the whole border (the border estimates the background).
        method: "color": Lab distance to the background colour, Otsu
            threshold; "otsu": Otsu threshold of the grey level, the side not
            holding the background is the object; "auto": "color", falling
            back to "otsu" if it finds almost nothing or almost everything.
        background: the background colour (RGB, same scale as `image`);
            default: the median of the border pixels.
        smooth_px: Gaussian smoothing (pixels) of the score before
            thresholding, against sensor noise and background texture.

    Returns:
        (H, W) boolean mask: the largest connected component, holes filled,
        after a morphological opening and closing.
    """
    if method not in ("auto", "otsu", "color"):
        raise WitherInputError(f"method must be 'auto', 'otsu' or 'color', got {method!r}")
    raw = np.asarray(image)
    a = _as_rgb_float(raw)
    h, w = a.shape[:2]
    bw = max(1, min(h, w) // 50)
    if background is None:
        bg = np.median(_border(a, bw), axis=0)
    else:
        bg = np.asarray(background, dtype=float).reshape(-1)
        if bg.shape != (3,) or not np.all(np.isfinite(bg)):
            raise WitherInputError(f"background must be an RGB triple, got {background!r}")
        if raw.dtype.kind in "ui":
            bg = bg / float(np.iinfo(raw.dtype).max)

    def by_color():
        lab = color.rgb2lab(a)
        bg_lab = color.rgb2lab(np.clip(bg, 0, 1).reshape(1, 1, 3))[0, 0]
        dist = np.linalg.norm(lab - bg_lab, axis=-1)
        return _otsu_split(ndimage.gaussian_filter(dist, smooth_px) if smooth_px > 0 else dist)

    def by_grey():
        grey = color.rgb2gray(a)
        grey = ndimage.gaussian_filter(grey, smooth_px) if smooth_px > 0 else grey
        fg = _otsu_split(grey)
        # Whichever side holds most of the border is the background.
        return ~fg if _border(fg[..., None], bw).mean() > 0.5 else fg

    fg = by_grey() if method == "otsu" else by_color()
    if method == "auto" and not 0.001 < fg.mean() < 0.95:
        fg = by_grey()
    radius = max(1, round(min(h, w) / 200))
    disk = morphology.disk(radius).astype(bool)
    fg = ndimage.binary_opening(fg, structure=disk)
    fg = ndimage.binary_closing(fg, structure=disk)
    labels, n = ndimage.label(fg)
    if n == 0:
        raise WitherInputError("no object found in the photo (is the background plain and the object in view?)")
    sizes = ndimage.sum_labels(fg, labels, index=np.arange(1, n + 1))
    fg = labels == (1 + int(np.argmax(sizes)))
    return ndimage.binary_fill_holes(fg)


def _cameras_for(desc: dict, n_photos: int, width: int, height: int) -> list[Camera]:
    """Cameras, one per photo, from a simple description (see masks_from_photos)."""
    if not isinstance(desc, dict):
        raise WitherInputError("cameras_description must be a dict")
    common = {k: desc[k] for k in ("distance", "elevation_deg", "azimuth_deg", "yfov", "target") if k in desc}
    if "turntable" in desc:
        n = desc["turntable"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise WitherInputError(f"turntable must be a positive number of views, got {n!r}")
        if n_photos % n:
            raise WitherInputError(f"{n_photos} photos do not make whole turns of a {n}-view turntable")
        missing = [k for k in ("distance", "elevation_deg", "yfov") if k not in desc]
        if missing:
            raise WitherInputError(f"turntable description lacks {', '.join(missing)}")
        cams = orbit_cameras(n, desc["distance"], desc["elevation_deg"], desc["yfov"], width, height,
                             desc.get("target", (0.0, 0.0, 0.0)), azimuth0_deg=desc.get("azimuth0_deg", 0.0))
        return [cams[i % n] for i in range(n_photos)]
    views = desc.get("views")
    if not isinstance(views, list) or len(views) != n_photos:
        raise WitherInputError("cameras_description needs 'turntable' or a 'views' list with one entry per photo")
    cams = []
    for i, v in enumerate(views):
        v = {**common, **(v or {})}
        missing = [k for k in ("distance", "elevation_deg", "azimuth_deg", "yfov") if k not in v]
        if missing:
            raise WitherInputError(f"views[{i}] lacks {', '.join(missing)}")
        cams.append(camera_from_description(v["distance"], v["elevation_deg"], v["azimuth_deg"], v["yfov"],
                                            width, height, v.get("target", (0.0, 0.0, 0.0)),
                                            name=v.get("name", f"view_{i:03d}")))
    return cams


def masks_from_photos(
    photo_paths,
    out_dir: str | os.PathLike,
    cameras_description: dict,
    *,
    times_s=None,
    method: str = "auto",
    background=None,
) -> Path:
    """Segment photos, write their masks and a silhouette manifest.

    Arguments:
        photo_paths: photo files, all the same size.
        out_dir: where `masks/*.png` and `manifest.json` are written.
        cameras_description: either a turntable,
            `{"turntable": N, "distance", "elevation_deg", "yfov"[, "azimuth0_deg", "target"]}`
            (photo i is view i mod N, so several whole turns may be given), or
            one view per photo, `{"views": [{"distance", "elevation_deg",
            "azimuth_deg", "yfov"[, "target", "name"]}, ...]}`, where keys
            given beside "views" are defaults. Angles in degrees, yfov in radians.
        times_s: time of each photo in seconds (default: all 0).
        method, background: as in `photo_to_mask`.

    Returns:
        The manifest's path.
    """
    paths = [Path(p) for p in photo_paths]
    if not paths:
        raise WitherInputError("no photos given")
    times = [0.0] * len(paths) if times_s is None else list(times_s)
    if len(times) != len(paths):
        raise WitherInputError(f"{len(times)} times for {len(paths)} photos")
    images = []
    for p in paths:
        if not p.is_file():
            raise WitherInputError(f"photo not found: {p}")
        try:
            images.append(np.asarray(iio.imread(p.read_bytes())))
        except Exception as e:  # imageio raises many types for unreadable files
            raise WitherInputError(f"cannot read photo {p}: {e}") from None
    h, w = images[0].shape[:2]
    if any(im.shape[:2] != (h, w) for im in images):
        raise WitherInputError("all photos must have the same size")
    cams = _cameras_for(cameras_description, len(paths), w, h)
    out = Path(out_dir)
    observations = []
    for i, (p, im, cam, t) in enumerate(zip(paths, images, cams, times)):
        rel = f"masks/{i:04d}_{p.stem}.png"
        try:
            mask = photo_to_mask(im, method=method, background=background)
            check_mask(mask, "the segmentation")
        except WitherInputError as e:
            raise WitherInputError(f"{p}: {e}") from None
        write_mask(out / rel, mask)
        observations.append({"time_s": t, "camera": cam.name, "mask": rel})
    unique = list({c.name: c for c in cams}.values())
    manifest = out / "manifest.json"
    write_manifest(manifest, unique, observations)
    return manifest
