"""Accuracy: how large each photo's fit-view mask is against the truth's exact silhouette, by day (issue 29).

    python benchmarks/accuracy_photo_masks.py --fruit apple --seed 3 [--views 6 --days 0,4,8] [--fit-px 128]

The experiment of `data_synthetic.board_photos.drying_experiment`, calibrated and segmented as
`wither photos` does; per photo, the fit view's mask (``--fit-px``, the fit's), the same
crop at 4x (``4 x fit-px``) and the fit view's coverage (`fitting.photos.fit_view_coverage`: each
view pixel's fraction of samples on the photo's mask, whose sum is the area the fit's sub-pixel
target encloses) are compared with the truth's placed skin, rasterised (hard, pixel
centres) at 4x through the calibrated camera (what the masks alone err by) and through the
true one (the calibration's share too). The dilation is (mask area - true area) / true
outline length, in fit-view pixels; per day its mean, and the mean's change from day 0 as a
linear size error, (d_t - d_0) / R with R = 2 area / outline: what a size fitted to that day's
masks errs by, before any rest surface or physics. Last, the RMS of every photo's dilation about
the shoot's mean in photo pixels: the per-photo outline error `fitting.photos.PHOTO_OUTLINE_ERROR_PX`
is calibrated from (docs/fitting.md).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from data_synthetic.board_photos import EXPERIMENT_FRUITS, drying_experiment  # noqa: E402


def _outline_length(mask: np.ndarray) -> float:
    import cv2

    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return float(sum(cv2.arcLength(c, True) for c in contours))


def measure(folder: Path, days, views: int, seed: int, fruit: str, fit_px: int) -> list[dict]:
    """Per photo ``{"day", "dilation_px": {"mask", "mask_4x"} x {"calibrated", "true"}, "radius_px"}``."""
    import fitting
    from fitting.photos._calibration import Intrinsics, PhotoPose
    from fitting.silhouettes._raster import hard_silhouette

    truth = drying_experiment(folder, days, views=views, seed=seed, fruit=fruit)
    table = fitting.read_photo_table(folder / "photos.csv")
    spec = fitting.photos.read_board(folder / "board" / "board.json")
    cal = fitting.calibrate(table.paths, spec)
    preset = __import__("wither_jax").load_fruit(fruit)
    size_m = (float(preset.diameter_m), float(preset.diameter_m))
    true_cams = [c for day in truth["truths"] for c in day]
    placed = [m for m, day in zip(truth["placed"], truth["truths"]) for _ in day]
    rows = []
    for path, t, pose, tc, mesh in zip(table.paths, table.times_s, cal.photos, true_cams, placed):
        image = fitting.photos.undistort(fitting.photos.read_photo(path), cal.intrinsics)
        mask = fitting.segment_photo(image, cal.intrinsics, pose, spec, size_m, name=str(path))
        true_i = Intrinsics(tc.width, tc.height, tc.fx, tc.fy, tc.cx, tc.cy)
        true_p = PhotoPose(str(path), tc.rotation, tc.translation, 0.0, 0)
        row = {"day": t / 86400, "dilation_px": {}}
        for cam_name, (intr, ps) in {"calibrated": (cal.intrinsics, pose), "true": (true_i, true_p)}.items():
            cam, small = fitting.photos.fit_view(mask, cal.intrinsics, pose, size=fit_px)
            _, soft = fitting.photos.fit_view_coverage(mask, cal.intrinsics, pose, size=fit_px)
            row["photo_px_per_fit_px"] = float(cal.intrinsics.fx / float(cam.focal_px()))
            _, big = fitting.photos.fit_view(mask, cal.intrinsics, pose, size=4 * fit_px)
            cam4, _ = fitting.photos.fit_view(mask, intr, ps, size=4 * fit_px)
            exact = np.asarray(hard_silhouette(np.asarray(mesh.vertices), np.asarray(mesh.faces), cam4, cull_backfaces=True))
            area = exact.sum() / 16.0
            length = _outline_length(exact) / 4.0
            row["dilation_px"][cam_name] = {"mask": float((small.sum() - area) / length), "mask_4x": float((big.sum() / 16.0 - area) / length),
                                            "coverage": float((soft.sum() - area) / length)}
            row["radius_px"] = float(2 * area / length)
        rows.append(row)
    return rows, truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fruit", default="apple", choices=tuple(EXPERIMENT_FRUITS))
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--views", type=int, default=6)
    ap.add_argument("--days", default="0,4,8")
    ap.add_argument("--fit-px", type=int, default=128)
    args = ap.parse_args(argv)
    days = tuple(int(d) for d in args.days.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        rows, _ = measure(Path(tmp), days, args.views, args.seed, args.fruit, args.fit_px)
    for cam in ("calibrated", "true"):
        for kind in ("mask", "mask_4x", "coverage"):
            by_day = {d: np.array([r["dilation_px"][cam][kind] for r in rows if r["day"] == d]) for d in days}
            radius = np.mean([r["radius_px"] for r in rows])
            d0 = by_day[days[0]].mean()
            print(f"{cam:10s} {kind:7s}: " + "; ".join(
                f"day {d} dilation {v.mean():+.3f} px (sd {v.std(ddof=1):.3f}), size {(v.mean() - d0) / radius:+.3%}" for d, v in by_day.items())
                  + f"  (R {radius:.1f} px)")
    for kind in ("mask", "coverage"):
        d = np.array([r["dilation_px"]["calibrated"][kind] * r["photo_px_per_fit_px"] for r in rows])
        print(f"per photo, the fit view's {kind} dilation in photo px about the shoot's mean: RMS {np.sqrt(np.mean((d - d.mean()) ** 2)):.4f} "
              f"(n {len(d)}, mean {d.mean():+.4f}; photo px per fit-view px {np.mean([r['photo_px_per_fit_px'] for r in rows]):.3f})")
    return rows


if __name__ == "__main__":
    main()
