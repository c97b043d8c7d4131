"""The silhouette manifest: cameras and timed mask observations, as JSON.

    {"cameras": [{"name": str, "width": int, "height": int, "yfov": radians,
                  "pose": 4x4 camera-to-world, "znear"?: float, "zfar"?: float}],
     "observations": [{"time_s": float >= 0, "camera": name,
                       "mask": "path/relative/to/the/manifest.png"}]}
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import imageio.v3 as iio
import numpy as np
from jaxtyping import Bool, Float

from wither_jax import WitherInputError, atomic_write

from ._camera import Camera


@dataclasses.dataclass(frozen=True)
class Observation:
    """One silhouette: `mask` (H, W) bool seen by camera `camera` at `time_s`; optionally its
    `coverage`, (H, W) floats in [0, 1] (each pixel's fraction on the fruit, above 1/2 exactly on
    `mask`), from which a fit draws its target's sub-pixel outline (`soft_target`)."""

    time_s: float
    camera: str
    mask: Bool[np.ndarray, "H W"]
    mask_path: str
    coverage: Float[np.ndarray, "H W"] | None = None


def _write_in_new_folders(path: Path, data: bytes) -> None:
    """`wither_jax.atomic_write`, the folders made first."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, data)


def write_mask(path: str | os.PathLike, mask: Bool[np.ndarray, "H W"]) -> None:
    """Write a boolean mask as an 8-bit PNG (0 / 255), atomically.

    Arguments:
        path: destination (.png).
        mask: 2-D boolean array.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise WitherInputError(f"mask must be 2-D, got shape {m.shape}")
    _write_in_new_folders(Path(path), iio.imwrite("<bytes>", (m.astype(bool) * 255).astype(np.uint8), extension=".png"))


def read_mask(path: str | os.PathLike) -> Bool[np.ndarray, "H W"]:
    """Read a mask image: foreground where the (first channel / luminance) value exceeds half its range.

    Arguments:
        path: image file.

    Returns:
        (H, W) boolean array.
    """
    path = Path(path)
    if not path.is_file():
        raise WitherInputError(f"mask file not found: {path}")
    try:
        a = np.asarray(iio.imread(path.read_bytes()))  # bytes: no handle leaks on a bad file
    except Exception as e:  # imageio raises many types for unreadable files
        raise WitherInputError(f"cannot read mask {path}: {e}") from None
    if a.ndim == 3:
        a = a[..., 0]
    if a.ndim != 2:
        raise WitherInputError(f"mask {path} is not a 2-D image (shape {a.shape})")
    top = 1.0 if a.dtype.kind in "fb" else float(np.iinfo(a.dtype).max)
    return a.astype(float) > 0.5 * top


def check_mask(mask, where: str) -> None:
    """Refuse a mask no silhouette fit can use: an empty one, or one whose foreground covers the
    image's whole border (all white, or inverted: the fruit black on white), where the fruit
    would fill the view past every edge and the fit would match nothing it can see.

    Arguments:
        mask: (H, W) bool.
        where: the mask as said in the error (a file, an observation).

    Raises:
        WitherInputError: naming ``where``.
    """
    m = np.asarray(mask, bool)
    if not m.any():
        raise WitherInputError(f"{where}: the mask is empty (no fruit pixel)")
    if m.all():
        raise WitherInputError(f"{where}: the mask is all fruit (every pixel white); a silhouette needs background around the fruit")
    if m[0].all() and m[-1].all() and m[:, 0].all() and m[:, -1].all():
        raise WitherInputError(f"{where}: the mask's foreground covers the whole border of the image; is it inverted "
                               "(the fruit must be white on black)?")


def _camera_to_json(cam: Camera) -> dict:
    return {
        "name": cam.name, "width": cam.width, "height": cam.height, "yfov": float(cam.yfov),
        "pose": np.asarray(cam.pose, dtype=float).tolist(), "znear": float(cam.znear), "zfar": float(cam.zfar),
    }


def _number(x, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise WitherInputError(f"{what} must be a finite number, got {x!r}")
    return float(x)


def _camera_from_json(entry, i: int, where: str) -> Camera:
    if not isinstance(entry, dict):
        raise WitherInputError(f"{where}: cameras[{i}] must be an object")
    missing = [k for k in ("name", "width", "height", "yfov", "pose") if k not in entry]
    if missing:
        raise WitherInputError(f"{where}: cameras[{i}] lacks {', '.join(missing)}")
    label = f"{where}: camera {entry['name']!r}"
    pose = entry["pose"]
    try:
        pose_arr = np.array(pose, dtype=float)
    except (TypeError, ValueError):
        raise WitherInputError(f"{label}: pose must be a 4x4 array of numbers") from None
    if pose_arr.shape != (4, 4) or not np.all(np.isfinite(pose_arr)):
        raise WitherInputError(f"{label}: pose must be a 4x4 array of finite numbers")
    kw = {k: _number(entry[k], f"{label}: {k}") for k in ("znear", "zfar") if k in entry}
    try:
        return Camera(entry["name"], entry["width"], entry["height"], _number(entry["yfov"], f"{label}: yfov"),
                      pose_arr, **kw)
    except WitherInputError as e:
        raise WitherInputError(f"{where}: {e}") from None


def load_manifest(path: str | os.PathLike) -> tuple[dict[str, Camera], list[Observation]]:
    """Read and validate a silhouette manifest and its masks.

    Arguments:
        path: the manifest JSON; mask paths are relative to its folder.

    Returns:
        `(cameras, observations)`: cameras by name, and observations in file
        order with their masks loaded as boolean arrays.
    """
    path = Path(path)
    if not path.is_file():
        raise WitherInputError(f"manifest not found: {path}")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise WitherInputError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(doc, dict):
        raise WitherInputError(f"{path}: the manifest must be a JSON object")
    for key in ("cameras", "observations"):
        if not isinstance(doc.get(key), list) or not doc[key]:
            raise WitherInputError(f"{path}: '{key}' must be a non-empty list")
    cameras: dict[str, Camera] = {}
    for i, entry in enumerate(doc["cameras"]):
        cam = _camera_from_json(entry, i, str(path))
        if cam.name in cameras:
            raise WitherInputError(f"{path}: camera name {cam.name!r} appears twice")
        cameras[cam.name] = cam
    observations = []
    for i, ob in enumerate(doc["observations"]):
        where = f"{path}: observations[{i}]"
        if not isinstance(ob, dict):
            raise WitherInputError(f"{where} must be an object")
        missing = [k for k in ("time_s", "camera", "mask") if k not in ob]
        if missing:
            raise WitherInputError(f"{where} lacks {', '.join(missing)}")
        t = _number(ob["time_s"], f"{where}: time_s")
        if t < 0:
            raise WitherInputError(f"{where}: time_s must be >= 0, got {t}")
        if ob["camera"] not in cameras:
            raise WitherInputError(f"{where}: unknown camera {ob['camera']!r} (known: {', '.join(cameras)})")
        if not isinstance(ob["mask"], str) or not ob["mask"]:
            raise WitherInputError(f"{where}: mask must be a relative file path")
        cam = cameras[ob["camera"]]
        mask = read_mask(path.parent / ob["mask"])
        if mask.shape != (cam.height, cam.width):
            raise WitherInputError(
                f"{where}: mask {ob['mask']} is {mask.shape[1]}x{mask.shape[0]} but camera "
                f"{cam.name!r} is {cam.width}x{cam.height}"
            )
        check_mask(mask, f"{where}: {path.parent / ob['mask']}")
        observations.append(Observation(t, cam.name, mask, ob["mask"]))
    return cameras, observations


def write_manifest(path: str | os.PathLike, cameras, observations) -> None:
    """Write a silhouette manifest atomically (masks must already be written).

    Arguments:
        path: destination JSON.
        cameras: `Camera`s (a list, or a dict by name).
        observations: `Observation`s, or dicts with "time_s", "camera" and
            "mask" (a path relative to the manifest's folder).
    """
    cams = list(cameras.values()) if isinstance(cameras, dict) else list(cameras)
    if not cams or not all(isinstance(c, Camera) for c in cams):
        raise WitherInputError("write_manifest: cameras must be a non-empty collection of Camera")
    names = [c.name for c in cams]
    if len(set(names)) != len(names):
        raise WitherInputError("write_manifest: camera names must be unique")
    obs = []
    for i, ob in enumerate(observations):
        if isinstance(ob, Observation):
            ob = {"time_s": ob.time_s, "camera": ob.camera, "mask": ob.mask_path}
        if not isinstance(ob, dict) or any(k not in ob for k in ("time_s", "camera", "mask")):
            raise WitherInputError(f"write_manifest: observations[{i}] needs time_s, camera and mask")
        t = _number(ob["time_s"], f"write_manifest: observations[{i}].time_s")
        if t < 0:
            raise WitherInputError(f"write_manifest: observations[{i}].time_s must be >= 0, got {t}")
        if ob["camera"] not in names:
            raise WitherInputError(f"write_manifest: observations[{i}] names unknown camera {ob['camera']!r}")
        obs.append({"time_s": t, "camera": ob["camera"], "mask": str(ob["mask"])})
    if not obs:
        raise WitherInputError("write_manifest: no observations")
    doc = {"cameras": [_camera_to_json(c) for c in cams], "observations": obs}
    _write_in_new_folders(Path(path), (json.dumps(doc, indent=1) + "\n").encode())
