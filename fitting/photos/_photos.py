"""From a person's photos of a fruit on the printed board to what a silhouette fit needs.

The steps, each usable alone:

* `read_photo_table`: ``PHOTOS.csv`` (``path,time_days``; paths relative to the CSV) -> the
  photos and their times; the earliest time's photos build the rest mesh.
* `fitting.calibrate` (all photos: one camera, a pose per photo), `fitting.photos.undistort`,
  `fitting.segment_photo` -> a mask per photo.
* `fitting.visual_hull` of the earliest photos' masks: the rest surface.
* `fit_view`: a photo's mask and camera cropped to the fruit and resampled to a square of
  ``size`` pixels with square pixels (the silhouette fit works at that size); `fit_px`
  chooses it from the fruit's size in the photos (their own resolution, at most 512 px: a
  phone's 4000-pixel photo would cost 60x more and say little more about a 7 cm fruit).
* `photo_observations`: every photo's `fit_view` as the cameras and observations of
  `fitting.fit_silhouettes`; `write_fit_overlays` and `plot_mass_fit` show the fit.
* `check_mass_units`: scale readings against the fruit the photos show (wrong units refused).

Frames: the board's (origin at the chessboard's centre, z up out of the paper, metres) is
the world frame of every camera, of the rest mesh and of the poses (`fitting.Registration`,
vertical axis +z).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from wither_jax import WitherInputError, atomic_write

from ._calibration import Intrinsics, PhotoPose, check_distinct_photos
from ..silhouettes._camera import Camera, camera_from_opencv
from ..silhouettes._manifest import Observation
from ..silhouettes._loss import mask_outline
from ..curves._targets import CurveTarget, curve_target

PHOTO_COLUMNS = ("path", "time_days")


@dataclasses.dataclass(frozen=True)
class PhotoTable:
    """The photos of a drying experiment.

    Attributes:
        paths: the photo files (resolved against the table's folder).
        times_s: when each was taken, seconds from the first photos.
        source: the table's path.
        origin_s: the first photos' time on the table's own clock, s (``time_days`` x 86400):
            what `on_photo_clock` takes off other times (the scale readings') to put them on
            ``times_s``'s clock.
    """

    paths: tuple
    times_s: tuple
    source: str
    origin_s: float = 0.0

    @property
    def rest_time_s(self) -> float:
        """The earliest time: its photos build the rest mesh."""
        return min(self.times_s)

    def at(self, time_s: float) -> list[int]:
        """Indices of the photos taken at ``time_s``."""
        return [k for k, t in enumerate(self.times_s) if t == time_s]


def read_photo_table(path) -> PhotoTable:
    """Read ``PHOTOS.csv``: columns ``path,time_days``, one row per photo.

    Arguments:
        path: the CSV; relative photo paths are relative to its folder.

    Returns:
        The `PhotoTable` (times in seconds).

    Raises:
        WitherInputError: an unreadable table, missing columns, a bad or negative time, a photo
            that does not exist or is given twice (the same file or a copy), or fewer than two
            photos at some time (one line, naming the row).
    """
    path = Path(path)
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
            header = rows[0].keys() if rows else []
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise WitherInputError(f"{path}: cannot read the photo table ({e.__class__.__name__}: {e})") from None
    missing = [c for c in PHOTO_COLUMNS if c not in header]
    if not rows or missing:
        raise WitherInputError(f"{path}: needs the columns {', '.join(PHOTO_COLUMNS)} and at least one row"
                               + (f" (missing: {', '.join(missing)})" if missing else ""))
    paths, times = [], []
    for n, row in enumerate(rows, start=2):
        try:
            t = float(row["time_days"])
        except (TypeError, ValueError):
            raise WitherInputError(f"{path}, line {n}: time_days must be a number, got {row['time_days']!r}") from None
        if not (math.isfinite(t) and t >= 0):
            raise WitherInputError(f"{path}, line {n}: time_days must be a finite number >= 0, got {t:g}")
        photo = Path(row["path"] or "")
        photo = photo if photo.is_absolute() else path.parent / photo
        if not row["path"] or not photo.is_file():
            raise WitherInputError(f"{path}, line {n}: photo {row['path']!r} not found")
        paths.append(photo)
        times.append(t * 86400.0)
    check_distinct_photos(paths, where=lambda k: f"{path}, line {k + 2}: photo {rows[k]['path']!r}")
    t0 = min(times)
    times = [t - t0 for t in times]
    for t in sorted(set(times)):
        if times.count(t) < 2:
            raise WitherInputError(f"{path}: only one photo at day {(t + t0) / 86400:g}; every day needs at least two views")
    return PhotoTable(tuple(paths), tuple(times), str(path), t0)


def on_photo_clock(curve: CurveTarget, table: PhotoTable) -> CurveTarget:
    """``curve`` (the scale readings) on the photos' clock: its times less the first photos' time,
    so that a reading and a photo of the same day are at the same time of the fit.

    Arguments:
        curve: the readings, on the clock of the photo table's ``time_days``.
        table: the `PhotoTable`.

    Returns:
        The same readings, times shifted by ``-table.origin_s``.

    Raises:
        WitherInputError: a reading before the first photos (the fit starts at the fruit they show).
    """
    times = np.asarray(curve.times_s) - table.origin_s
    if times[0] < -1e-6:
        raise WitherInputError(f"{curve.source}: the first reading is at day {curve.times_s[0] / 86400:g}, before the first photos "
                               f"(day {table.origin_s / 86400:g} of {table.source}); the fit starts at the fruit those photos show: "
                               "drop the earlier readings, or number both files' days alike")
    return curve_target(np.maximum(times, 0.0), curve.values, curve.quantity, curve.sigma, source=curve.source,
                        value_column=curve.value_column)


FIT_PX_LIMIT = 512  # the largest fit view `fit_px` chooses: a (512 px)^2 view is ~16x a 128 px one's pixels
FIT_PX_MULTIPLE = 16


def _crop_box(m, intrinsics: Intrinsics, margin: float):
    """The crop of `fit_view`: its centre ``(uc, vc)`` and size ``(bw, bh)`` in source pixels."""
    v, u = np.nonzero(m)
    fx, fy = intrinsics.fx, intrinsics.fy
    # Box centre and half-size in the ``pixels`` convention (corner origin): the mask's pixels
    # span [u, u + 1) x [v, v + 1).
    uc, vc = 0.5 * (u.min() + u.max() + 1), 0.5 * (v.min() + v.max() + 1)
    half = 0.5 * max((u.max() + 1 - u.min()) / fx, (v.max() + 1 - v.min()) / fy) * (1 + 2 * margin)  # in x/z units
    return uc, vc, 2 * half * fx, 2 * half * fy


def _crop_sides(masks, intrinsics: Intrinsics, margin: float) -> list[float]:
    """Each non-empty mask's `fit_view` crop side (the larger of its width and height), source pixels."""
    sides = []
    for m in masks:
        m = np.asarray(m, bool)
        if m.any():
            _, _, bw, bh = _crop_box(m, intrinsics, margin)
            sides.append(max(bw, bh))
    if not sides:
        raise WitherInputError("every mask is empty: no fruit to size the fit views by")
    return sides


#: The outline error of a photo's mask that a fit cannot see in its residuals, photo pixels, each
#: photo's independent of the others' (a day of n photos: this over sqrt(n)). Calibrated on the
#: synthetic drying experiments' masks alone, apart from the shoots the coverage was checked on:
#: the rest-surface refinement's free per-day sizes against the truth's (what the masks say each
#: day's size is, before any physics), apple seeds 10 and 11 and pear seed 10, 6 views x days 0,
#: 4, 8: errors e_t of +0.006, -0.042, -0.003, -0.004, -0.083, -0.209 px (the size error times
#: the masks' 2 area / outline); a day's error, against day 0's, sqrt(mean e^2 / 2) = 0.066 px,
#: times sqrt(6) views. benchmarks/RESULTS.md, docs/fitting.md.
PHOTO_OUTLINE_ERROR_PX = 0.16


def outline_floor_px(masks, intrinsics: Intrinsics, size: int, *, photo_px: float | None = None, margin: float = 0.25) -> float:
    """``photo_px`` (default `PHOTO_OUTLINE_ERROR_PX`) in the pixels of ``size``-pixel fit views
    (`fit_view`): scaled by ``size`` over the crops' median side in the photos' pixels; for
    `fitting.IntervalOptions`'s ``outline_floor_px``."""
    photo_px = PHOTO_OUTLINE_ERROR_PX if photo_px is None else float(photo_px)
    return float(photo_px * size / np.median(_crop_sides(masks, intrinsics, margin)))


def fit_px(masks, intrinsics: Intrinsics, *, margin: float = 0.25, limit: int = FIT_PX_LIMIT) -> tuple[int, dict]:
    """The fit views' size from the fruit's size in the photos: the largest `fit_view` crop's
    side in the photos' own pixels (so that no photo is compared below its resolution),
    rounded up to a multiple of 16, at most ``limit`` (and at least 64).

    Arguments:
        masks: the photos' (H, W) bool masks (undistorted).
        intrinsics: the calibrated camera.
        margin: the crop's margin (as `fit_view`).
        limit: the largest size chosen, px.

    Returns:
        ``(size, why)``: the size and what it was chosen from (for fit.json): the crops' sides
        in source pixels (smallest, median, largest) and whether ``limit`` capped it.
    """
    sides = _crop_sides(masks, intrinsics, margin)
    want = int(-(-math.ceil(max(sides)) // FIT_PX_MULTIPLE) * FIT_PX_MULTIPLE)
    size = int(min(max(want, 64), int(limit)))
    return size, {"crop_side_src_px": {"min": float(min(sides)), "median": float(np.median(sides)), "max": float(max(sides))},
                  "wanted_px": want, "limit_px": int(limit), "capped": want > limit}


def fit_view(mask, intrinsics: Intrinsics, pose: PhotoPose, *, size: int = 128, margin: float = 0.25,
             name: str = "photo", supersample: int = 5) -> tuple[Camera, np.ndarray]:
    """A photo's mask and camera, cropped to the fruit and resampled to ``size`` x ``size`` square pixels:
    `fit_view_coverage`'s coverage kept where it is more than 1/2. The sample count is odd, so that
    no pixel of a bool mask's view ties at exactly 1/2: with 4 x 4 samples, an edge between a
    pixel's second and third sample columns ties, and keeping the ties dilated every outline by
    ~0.08 px (a disc's area +0.39 % at 128 px, against +0.09 % now: `tests/test_fit_px.py`).

    Returns:
        ``(camera, mask)``: the `fitting.Camera` of the crop (board frame as world) and its
        (size, size) bool mask.
    """
    camera, cover = fit_view_coverage(mask, intrinsics, pose, size=size, margin=margin, name=name, supersample=supersample)
    return camera, cover > 0.5


def fit_view_coverage(mask, intrinsics: Intrinsics, pose: PhotoPose, *, size: int = 128, margin: float = 0.25,
                      name: str = "photo", supersample: int = 5) -> tuple[Camera, np.ndarray]:
    """A photo's mask (or coverage) and camera, cropped to the fruit and resampled to ``size`` x ``size``
    square pixels, each pixel its covered fraction.

    The crop is the mask's bounding box grown by ``margin`` of its size on each side, made square
    in the camera's angles (so ``fx != fy`` becomes square pixels); each output pixel is the mean
    of ``mask`` at its ``supersample``^2 samples (nearest photo pixel): for a bool mask the fraction
    of them on it, for a coverage (each photo pixel's fraction on the fruit) the area on it. Either
    keeps what the photo says of the outline below a view pixel (`fitting.silhouettes.soft_target`).

    Arguments:
        mask: (H, W) bool mask, or floats in [0, 1], of the *undistorted* photo (``> 0.5``: the fruit).
        intrinsics: the calibrated camera (fx, fy, cx, cy; OpenCV convention).
        pose: the photo's pose in the board frame.
        size: the output's width and height, pixels.
        margin: the crop's margin around the mask, a fraction of its size.
        name: the camera's name.
        supersample: samples per output pixel along each axis, odd.

    Returns:
        ``(camera, coverage)``: the `fitting.Camera` of the crop (board frame as world) and its
        (size, size) float64 coverage in [0, 1].
    """
    import cv2

    src = np.asarray(mask)
    if src.dtype.kind in "biu":  # a mask (integers: nonzero is the fruit)
        src = src != 0
    elif not (src.dtype.kind == "f" and np.all((src >= 0) & (src <= 1))):
        raise WitherInputError(f"{name}: a mask must be bool (or integers), or a coverage of floats in [0, 1]; got {src.dtype}")
    m = src > 0.5 if src.dtype != bool else src
    if m.shape != (intrinsics.height, intrinsics.width):
        raise WitherInputError(f"{name}: mask is {m.shape[1]}x{m.shape[0]} but the camera is {intrinsics.width}x{intrinsics.height}")
    if not m.any():
        raise WitherInputError(f"{name}: the mask is empty")
    if int(supersample) != supersample or supersample < 1 or supersample % 2 == 0:
        raise WitherInputError(f"fit_view: supersample must be an odd number of samples a side, got {supersample!r}")
    fx = intrinsics.fx
    uc, vc, bw, bh = _crop_box(m, intrinsics, margin)  # the box in source pixels along x and y
    x0, y0 = uc - bw / 2, vc - bh / 2
    k = int(supersample)
    g = (np.arange(size * k) + 0.5) / k  # output pixel coordinates of the samples
    mx = (x0 + g * bw / size - 0.5).astype(np.float32)  # OpenCV source coordinates (centres at integers)
    my = (y0 + g * bh / size - 0.5).astype(np.float32)
    mx, my = np.meshgrid(mx, my)
    samples = cv2.remap(src.astype(np.float32), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    cover = samples.reshape(size, k, size, k).mean(axis=(1, 3), dtype=np.float64)
    f = fx * size / bw
    cx = (intrinsics.cx + 0.5 - x0) * size / bw - 0.5  # OpenCV convention in the crop
    cy = (intrinsics.cy + 0.5 - y0) * size / bh - 0.5
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    camera = camera_from_opencv(K, size, size, pose.rotation, pose.translation, name=name, znear=0.01, zfar=10.0)
    return camera, cover


def check_mass_units(mass_kg: float, volume_m3: float, density_kg_m3: float, source: str = "the scale readings") -> float:
    """The ratio of the first scale reading to the photographed fruit's mass; refuse wrong units.

    Arguments:
        mass_kg: the first reading, kg (as read from the CSV's unit).
        volume_m3: the rest mesh's volume.
        density_kg_m3: the fruit's density (its preset).
        source: what to call the readings in the error.

    Returns:
        The ratio (1 for a hull of exactly the fruit's volume and the preset's density).

    Raises:
        WitherInputError: a ratio outside [1/3, 3]: no visual hull is that far off, a unit is.
    """
    ratio = mass_kg / (volume_m3 * density_kg_m3)
    if not (1 / 3 <= ratio <= 3):
        raise WitherInputError(f"{source}: the first reading is {mass_kg * 1e3:.4g} g but the fruit in the photos "
                               f"({volume_m3 * 1e6:.0f} ml at {density_kg_m3:g} kg/m^3) weighs ~{volume_m3 * density_kg_m3 * 1e3:.0f} g; "
                               "wrong units (mass_g vs mass_kg)?")
    return ratio


def photo_names(table: PhotoTable) -> list[str]:
    """A unique name per photo (its file's stem, numbered where stems repeat)."""
    stems = [Path(p).stem for p in table.paths]
    return [s if stems.count(s) == 1 else f"{s}_{k:03d}" for k, s in enumerate(stems)]


def photo_observations(table: PhotoTable, intrinsics: Intrinsics, poses, masks, *, size: int | str = 128,
                       margin: float = 0.25) -> tuple[dict, list]:
    """The cameras and observations of a silhouette fit: every photo's `fit_view_coverage`, its
    fraction of samples on the photo's mask carried as the observation's ``coverage``, so that a
    fit's target has the sub-pixel outline the photo's pixels give, not the view's
    (`fitting.silhouettes.soft_target`), and its hard view (above 1/2) as the ``mask``.

    Arguments:
        table: the `PhotoTable`.
        intrinsics: the calibrated camera.
        poses: one `PhotoPose` per photo (`fitting.calibrate`'s ``photos``).
        masks: one (H, W) bool mask of the undistorted photo per photo.
        size, margin: as in `fit_view`; ``size="auto"``: `fit_px` of the masks.

    Returns:
        ``(cameras, observations)``: `Camera`s by photo name (`photo_names`) and one
        `fitting.Observation` per photo (``mask_path`` the photo's path).
    """
    if size == "auto":
        size = fit_px(masks, intrinsics, margin=margin)[0]
    cameras, observations = {}, []
    for name, path, t, pose, mask in zip(photo_names(table), table.paths, table.times_s, poses, masks):
        cam, cover = fit_view_coverage(mask, intrinsics, pose, size=size, margin=margin, name=name)
        cameras[name] = cam
        observations.append(Observation(float(t), name, cover > 0.5, str(path), cover))
    return cameras, observations


def write_fit_overlays(folder, fit, *, scale: int = 3) -> list[Path]:
    """One PNG per observation: the observed mask (grey), its outline (blue) and the fitted
    silhouette's outline (red), at ``scale`` x the fit's pixels; written atomically.

    Arguments:
        folder: where to write (created); files are named after the observations' cameras.
        fit: the `fitting.SilhouetteFit`.
        scale: pixel replication factor.

    Returns:
        The files written.
    """
    from PIL import Image


    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for o, s, target in zip(fit.observations, fit.silhouettes, fit.data.masks):
        observed = np.asarray(target) > 0.5
        fitted = np.asarray(s) > 0.5
        rgb = np.full(observed.shape + (3,), 255, np.uint8)
        rgb[observed] = (200, 200, 200)
        rgb[mask_outline(observed)] = (40, 90, 255)
        rgb[mask_outline(fitted)] = (230, 30, 30)
        big = np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)
        path = folder / f"{o.camera}.png"
        atomic_write(path, lambda tmp, im=big: Image.fromarray(im).save(tmp, format="PNG"))
        out.append(path)
    return out


def plot_mass_fit(path, fit) -> Path:
    """Fitted vs measured mass over time (``fit.report.stats["mass"]`` must be fitted); atomic PNG."""
    from ..curves._report import agg_subplots

    data = fit.data
    if not data.n_mass:
        raise WitherInputError("the fit has no scale readings to plot")
    obj = fit.objective
    t = np.asarray(fit.curve["time_s"]) / 86400
    m = np.asarray(fit.curve["mass_kg"])
    y = np.asarray(data.mass_kg)
    pred = np.interp(np.asarray(data.mass_times_s), np.asarray(fit.curve["time_s"]), m)
    a = float(obj.mass_scale(np.asarray(pred), data)) if obj.fit_mass_scale else 1.0
    sigma = np.asarray(fit.report.stats["mass"]["sigma_kg"])
    fig, ax = agg_subplots(1, 1, figsize=(5, 3.4), dpi=110)
    ax.plot(t, 1e3 * a * m, color="tab:red", label="fitted (masks and scale)")
    ax.errorbar(np.asarray(data.mass_times_s) / 86400, 1e3 * y, yerr=1e3 * sigma, fmt="o", color="k", ms=4, label="scale readings")
    ax.set_xlabel("time (days)")
    ax.set_ylabel("mass (g)")
    ax.legend(frameon=False)
    fig.tight_layout()
    path = Path(path)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))
    return path
