"""Accuracy: where on the outline each photo's mask errs against the truth's exact silhouette (issue 29).

    python benchmarks/accuracy_mask_regions.py --fruit pear --seed 10 [--views 6 --days 0,4,8] [--cache DIR]

The experiment of `data_synthetic.board_photos.drying_experiment`, calibrated and segmented as
`wither photos` does (`fitting.segment_photo`, the preset's diameter as width and height). Per
photo, at the photo's own resolution (the undistorted photo, the calibrated camera), the truth's
placed skin is projected and every triangle filled (``cv2.fillConvexPoly``, 8 x 8 subpixels a
photo pixel: the exact silhouette to 1/8 px), the mask is upsampled the same way, and each
subpixel where the two differ (+1 mask only, -1 truth only) is given to the nearest subpixel of
the exact outline. Each outline point is labelled by the height of the skin's vertex nearest to
it in the photo (a fraction of the fruit's height: foot < 0.1, body, upper 0.6-0.9, top > 0.9),
by what lies 3 photo px outside it in the photo (dark square, backdrop/grey, light square or
paper, by lightness), by whether it lies outside the segmentation's "probable fruit" cylinder
(`fitting.photos._segment._cylinder_region`, what the segmentation may not label fruit), and by
the fruit's lightness 3 px inside (shade / lit / highlight). Per label: the outline's length,
the net dilation (signed error area over that outline length, photo px: what a size fitted to
it errs by there), its RMS over the photos, and its share of the whole outline's net error.
``--cache`` keeps the rendered shoot (photos and truth) to re-run the segmentation alone.
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from data_synthetic.board_photos import EXPERIMENT_FRUITS, drying_experiment  # noqa: E402

SUB = 8  # subpixels a photo pixel, along each axis
HEIGHT_BANDS = (("foot", 0.0, 0.1), ("body", 0.1, 0.6), ("upper", 0.6, 0.9), ("top", 0.9, 1.01))
# lightness 0-255 3 px outside the outline
BACKGROUND_BANDS = (("dark square", 0, 90), ("backdrop/grey", 90, 185), ("light square", 185, 256))
FRUIT_BANDS = (("shade", 0, 60), ("lit", 60, 140), ("highlight", 140, 256))


def shoot(cache: Path, days, views, seed, fruit):
    """The rendered experiment in ``cache`` (rendered once); returns the truth dict."""
    done = cache / "truth.pkl"
    if done.exists():
        return pickle.loads(done.read_bytes())
    cache.mkdir(parents=True, exist_ok=True)
    truth = drying_experiment(cache, days, views=views, seed=seed, fruit=fruit)
    done.write_bytes(pickle.dumps(truth))
    return truth


def exact_silhouette(vertices, faces, intrinsics, pose, box):
    """(h*SUB, w*SUB) bool: the skin's projection filled triangle by triangle, in the photo crop ``box``."""
    import cv2

    from fitting.photos._segment import project_points

    x0, y0, x1, y1 = box
    uv = project_points(vertices, intrinsics, pose)
    # subpixel centres: photo pixel (i, j) covers [i-0.5, i+0.5]; subpixel k's centre is at i-0.5+(k+0.5)/SUB
    p = (uv - [x0 - 0.5, y0 - 0.5]) * SUB - 0.5
    shift = 4
    q = np.round(p * (1 << shift)).astype(np.int32)
    out = np.zeros(((y1 - y0) * SUB, (x1 - x0) * SUB), np.uint8)
    for f in faces:
        cv2.fillConvexPoly(out, q[f], 1, lineType=cv2.LINE_8, shift=shift)
    return out > 0, p


def analyse_photo(image, mask, vertices, faces, intrinsics, pose, probable):
    """Per outline subpixel: labels and the signed error area (photo px^2) given to it."""
    import cv2
    from scipy.spatial import cKDTree

    ys, xs = np.nonzero(mask)
    pad = 12
    box = (xs.min() - pad, ys.min() - pad, xs.max() + pad + 1, ys.max() + pad + 1)
    x0, y0, x1, y1 = box
    exact, p = exact_silhouette(vertices, faces, intrinsics, pose, box)
    m_up = np.kron(mask[y0:y1, x0:x1].astype(np.uint8), np.ones((SUB, SUB), np.uint8)) > 0
    err = m_up.astype(np.int8) - exact.astype(np.int8)
    e8 = exact.astype(np.uint8)
    outline = (e8 - cv2.erode(e8, np.ones((3, 3), np.uint8))) > 0
    oy, ox = np.nonzero(outline)
    # nearest outline subpixel of every subpixel
    _, labels = cv2.distanceTransformWithLabels((~outline).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    # labels are numbered over the zero pixels in raster order
    idx = np.zeros(labels.max() + 1, np.int64)
    idx[labels[outline]] = np.arange(len(oy))
    owner = idx[labels]
    signed = np.bincount(owner.ravel(), weights=err.ravel().astype(np.float64), minlength=len(oy)) / SUB**2
    absolute = np.bincount(owner.ravel(), weights=np.abs(err).ravel().astype(np.float64), minlength=len(oy)) / SUB**2
    # the outline's length, shared out over its subpixels
    contours, _ = cv2.findContours(e8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    length = sum(cv2.arcLength(c, True) for c in contours) / SUB
    # labels: height of the nearest projected vertex
    z = vertices[:, 2]
    zf = (z[cKDTree(p).query(np.stack([ox, oy], 1))[1]] - z.min()) / np.ptp(z)
    # outward normal from the exact silhouette's smoothed gradient, samples 3 px out and in
    blur = cv2.GaussianBlur(e8.astype(np.float32), (0, 0), 2.0 * SUB)
    gy, gx = np.gradient(blur)
    n = -np.stack([gx[oy, ox], gy[oy, ox]], 1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    u = x0 - 0.5 + (ox + 0.5) / SUB
    v = y0 - 0.5 + (oy + 0.5) / SUB
    light = np.asarray(image, np.float32).mean(axis=-1)

    def sample(k):
        uu = np.clip(np.rint(u + k * n[:, 0]).astype(int), 0, light.shape[1] - 1)
        vv = np.clip(np.rint(v + k * n[:, 1]).astype(int), 0, light.shape[0] - 1)
        return uu, vv

    uo, vo = sample(3.0)
    ui, vi = sample(-3.0)
    uc, vc = sample(0.0)
    return dict(signed=signed, absolute=absolute, weight=np.full(len(oy), length / len(oy)), z=zf, bg=light[vo, uo],
                fruit=light[vi, ui], clipped=probable[vc, uc] == 0, length=length,
                exact_area=exact.sum() / SUB**2, mask_area=float(m_up.sum()) / SUB**2)


def run(cache: Path, days, views, seed, fruit, size_m=None, **segment_kw):
    import fitting
    from fitting.photos._segment import _cylinder_region

    truth = shoot(cache, days, views, seed, fruit)
    table = fitting.read_photo_table(cache / "photos.csv")
    spec = fitting.photos.read_board(cache / "board" / "board.json")
    cal = fitting.calibrate(table.paths, spec)
    preset = __import__("wither_jax").load_fruit(fruit)
    size_m = (float(preset.diameter_m), float(preset.diameter_m)) if size_m is None else size_m  # wither photos' default
    placed = [m for m, day in zip(truth["placed"], truth["truths"]) for _ in day]
    photos = []
    for path, t, pose, mesh in zip(table.paths, table.times_s, cal.photos, placed):
        image = fitting.photos.undistort(fitting.photos.read_photo(path), cal.intrinsics)
        mask = fitting.segment_photo(image, cal.intrinsics, pose, spec, size_m, name=str(path), **segment_kw)
        probable = _cylinder_region(mask.shape, cal.intrinsics, pose, size_m[0] / 2 + fitting.photos._segment.PLACEMENT_M, 0.0,
                                    size_m[1] + fitting.photos._segment.PLACEMENT_M)
        r = analyse_photo(image, mask, np.asarray(mesh.vertices), np.asarray(mesh.faces), cal.intrinsics, pose, probable)
        r["day"] = t / 86400
        photos.append(r)
    return photos


def report(photos, days):
    def table(name, key, bands):
        print(f"\n{name:16s} | outline px/photo | net dilation px | RMS over photos px | mean |err| px | share of net")
        total = np.array([np.sum(p["signed"]) for p in photos])
        for label, lo, hi in bands:
            d, a, L, s = [], [], [], []
            for p in photos:
                sel = (key(p) >= lo) & (key(p) < hi)
                w = p["weight"][sel].sum()
                L.append(w)
                s.append(p["signed"][sel].sum())
                d.append(p["signed"][sel].sum() / w if w > 0 else np.nan)
                a.append(p["absolute"][sel].sum() / w if w > 0 else np.nan)
            d, a = np.array(d), np.array(a)
            ok = np.isfinite(d)
            if not ok.any():
                continue
            print(f"{label:16s} | {np.mean(L):16.1f} | {np.sum(s) / np.sum(L):+15.3f} | {np.sqrt(np.mean(d[ok] ** 2)):18.3f} | "
                  f"{np.nanmean(a):13.3f} | {np.sum(s) / np.sum(total):+.2f}")

    dil = np.array([(p["mask_area"] - p["exact_area"]) / p["length"] for p in photos])
    R = np.mean([2 * p["exact_area"] / p["length"] for p in photos])
    by_day = {d: dil[[p["day"] == d for p in photos]] for d in days}
    d0 = by_day[days[0]].mean()
    print("whole outline: " + "; ".join(f"day {d} dilation {v.mean():+.3f} px (sd {v.std(ddof=1):.3f}), size {(v.mean() - d0) / R:+.3%}"
                                        for d, v in by_day.items()) + f"  (R {R:.1f} photo px)")
    print(f"per-photo dilation RMS about the mean: {np.sqrt(np.mean((dil - dil.mean()) ** 2)):.4f} photo px (n {len(dil)})")
    table("height on fruit", lambda p: p["z"], HEIGHT_BANDS)
    table("background", lambda p: p["bg"], BACKGROUND_BANDS)
    table("fruit inside", lambda p: p["fruit"], FRUIT_BANDS)
    table("vs cylinder", lambda p: p["clipped"].astype(float), (("inside", 0, 0.5), ("outside (clipped)", 0.5, 2)))
    return dil


def main(argv=None):
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fruit", default="pear", choices=tuple(EXPERIMENT_FRUITS))
    ap.add_argument("--seed", type=int, default=10)
    ap.add_argument("--views", type=int, default=6)
    ap.add_argument("--days", default="0,4,8")
    ap.add_argument("--fruit-size-mm", default=None, help="W,H given to the segmentation (default: as wither photos, the preset's diameter twice)")
    ap.add_argument("--cache", default=None, help="folder keeping the rendered shoot (default: a temporary one)")
    args = ap.parse_args(argv)
    days = tuple(int(d) for d in args.days.split(","))
    size_m = None if args.fruit_size_mm is None else tuple(float(v) / 1e3 for v in args.fruit_size_mm.split(","))
    if args.cache:
        photos = run(Path(args.cache), days, args.views, args.seed, args.fruit, size_m)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            photos = run(Path(tmp), days, args.views, args.seed, args.fruit, size_m)
    report(photos, days)
    return photos


if __name__ == "__main__":
    main()
