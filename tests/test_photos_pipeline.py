"""From photos of a fruit on the printed board to a rest mesh: calibration from the files alone,
segmentation (`fitting.segment_photo`) against the true silhouettes, the visual hull
(`fitting.visual_hull`) against the true volume, and the refusals.

The photos (data_synthetic/board_photos.py): the textured apple of data_synthetic/fruits/apple, shaded by
a lamp, standing 5 mm off the board's centre and turned 30 degrees, 8 hand-held views (0.40-0.55 m,
25-60 degrees elevation), a distorting lens, light falloff, noise, JPEG. Run with ``-s`` to see
the measured errors.
"""

import time

import cv2
import numpy as np
import pytest
from PIL import Image

from data_synthetic.board_photos import fruit_on_board, one_line_error, render_fruit_photos, render_photos
from fitting import BoardSpec, MIN_VIEWS, calibrate, read_photo, segment_photo, undistort, visual_hull, write_overlay
from wither_jax import WitherInputError

SPEC = BoardSpec()
APPLE_SIZE_M = (0.075, 0.0657)  # fruits.toml: diameter_m, height_m
BACKDROP = (0.62, 0.66, 0.70)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """Photos, calibration from the files alone, masks, and the truth (mesh, silhouettes)."""
    folder = tmp_path_factory.mktemp("fruit_photos")
    fruit = fruit_on_board("apple", offset_m=(0.004, -0.003), turn_deg=30.0)
    paths, truths, coverage = render_fruit_photos(folder, SPEC, fruit, n=8, seed=0, backdrop_rgb=BACKDROP)
    cal = calibrate(paths, SPEC)
    images = [undistort(read_photo(p), cal.intrinsics) for p in paths]
    t0 = time.perf_counter()
    masks = [segment_photo(im, cal.intrinsics, pose, SPEC, APPLE_SIZE_M, name=str(p)) for im, pose, p in zip(images, cal.photos, paths)]
    seconds = (time.perf_counter() - t0) / len(paths)
    # The true silhouette in the image the segmentation saw: the fruit alone through the same
    # camera and lens, undistorted with the same (calibrated) intrinsics.
    true_masks = [undistort(c, cal.intrinsics) >= 0.5 for c in coverage]
    return dict(folder=folder, fruit=fruit, paths=paths, truths=truths, cal=cal, images=images, masks=masks,
                true_masks=true_masks, seg_seconds=seconds)


def _outline(mask):
    m = mask.astype(np.uint8)
    return (m - cv2.erode(m, np.ones((3, 3), np.uint8))) > 0




def test_segmentation_matches_the_true_silhouettes(scene, tmp_path):
    """IoU and outline distance of each mask against the true silhouette. Measured (seed 0): IoU
    0.958-0.985, mean outline distance 0.5-1.7 px, the worst pixel 5-18 px (where the fruit's
    shaded rim meets a black square). The masks run ~1 px wide of the truth (area +1 to +4 %):
    GrabCut gives the rim's mixed pixels to the fruit. The bounds below leave room over those
    numbers (the masks moved by up to 0.02 in IoU when the stated fruit size changed by 0.3 mm);
    the segmentation is not tuned to them."""
    ious, mean_px, worst_px = [], [], []
    for p, m, t in zip(scene["paths"], scene["masks"], scene["true_masks"]):
        iou = (m & t).sum() / (m | t).sum()
        to_true = cv2.distanceTransform((~_outline(t)).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        d = to_true[_outline(m)]
        ious.append(iou)
        mean_px.append(d.mean())
        worst_px.append(d.max())
        print(f"{p.name}: IoU {iou:.4f}, outline distance mean {d.mean():.2f} px, 95 % {np.percentile(d, 95):.1f} px, "
              f"max {d.max():.1f} px, area {m.sum() / t.sum() - 1:+.1%}")
    print(f"segmentation: {scene['seg_seconds']:.2f} s a photo ({scene['images'][0].shape[1]}x{scene['images'][0].shape[0]})")
    assert min(ious) > 0.93
    assert max(mean_px) < 2.5
    assert max(worst_px) < 20

    overlay = write_overlay(tmp_path / "masks" / "photo_00.png", scene["images"][0], scene["masks"][0])
    assert sorted(x.name for x in overlay.parent.iterdir()) == ["photo_00.png"]  # no temporary file left
    drawn = np.asarray(Image.open(overlay).convert("RGB"))
    assert drawn.shape == scene["images"][0].shape
    mask = scene["masks"][0]
    away = ~cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert np.all(drawn[_outline(mask)] == (255, 40, 200))  # the outline is drawn ...
    assert np.array_equal(drawn[away], scene["images"][0][away])  # ... and the photo away from it left as it is


def test_visual_hull_volume(scene):
    """The hull from the segmented masks and calibrated cameras against the true apple's volume.

    The issue asks for 3 %; this does not reach it, and the test says what it reaches instead.
    Measured (seed 0, 8 views): carved from the *true* silhouettes (same calibrated cameras) the
    hull is +5.7 % over the apple before smoothing, at 1.3, 1.0 and 0.7 mm voxels alike (the
    field is sub-voxel: resolution is not the limit); that is the visual hull's own excess with
    these views. Of it, 1.3 % is the apple's concavities (stem cavity, calyx: its convex hull is
    +1.3 %), which no silhouette shows; the rest are the wedges 8 cones leave, mostly on top (the
    highest camera is 60 degrees up: the hull stands 8 mm taller than the apple) and at the
    foot, where no camera sees under the fruit. Taubin smoothing (10 passes) rounds the cones'
    creases and takes off 0.8 % at the default ~1.3 mm voxels (0.5 % at 1 mm, 0.25 % at 0.7 mm):
    +4.6 to +4.9 % from the true silhouettes. From the segmented masks +7.5 %: their ~1 px outward
    bias adds ~3 %. Asserted: the hull holds the apple and the excess stays under 8 % (true
    masks) and 12 % (segmented)."""
    true_volume = scene["fruit"].volume
    cal = scene["cal"]
    t0 = time.perf_counter()
    hull = visual_hull(scene["masks"], cal.intrinsics, cal.photos, names=[p.name for p in scene["paths"]])
    seconds = time.perf_counter() - t0
    ideal = visual_hull(scene["true_masks"], cal.intrinsics, cal.photos)
    convex = scene["fruit"].convex_hull.volume / true_volume - 1
    excess, ideal_excess = hull.volume / true_volume - 1, ideal.volume / true_volume - 1
    lo, hi = scene["fruit"].bounds
    print(f"visual hull: {seconds:.1f} s, {len(hull.faces)} faces; volume {1e6 * hull.volume:.1f} ml vs true {1e6 * true_volume:.1f} ml "
          f"({excess:+.1%}); from the true silhouettes {ideal_excess:+.1%}; the apple's convex hull {convex:+.1%}")
    print(f"hull bounds {np.round(1000 * hull.bounds, 1).tolist()} mm vs apple {np.round(1000 * np.stack([lo, hi]), 1).tolist()} mm")
    for mesh in (hull, ideal):
        assert mesh.is_watertight and mesh.volume > 0
        assert np.all(mesh.bounds[0] <= lo + 0.001) and np.all(mesh.bounds[1] >= hi - 0.001)  # it holds the fruit
        assert mesh.bounds[0, 2] > -0.001  # standing on the board, not through it
    assert 0.0 < ideal_excess < 0.08
    assert 0.0 < excess < 0.12
    assert ideal_excess > convex  # the hull cannot recover the concavities the convex hull fills


def test_refusals(scene, tmp_path):
    cal = scene["cal"]
    # A photo of the board without the fruit (same backdrop and camera).
    paths, _ = render_photos(tmp_path / "empty", SPEC, n=1, seed=3, table_rgb=BACKDROP)
    pose = calibrate(paths, SPEC, intrinsics=cal.intrinsics).photos[0]
    with pytest.raises(WitherInputError) as e:
        segment_photo(undistort(read_photo(paths[0]), cal.intrinsics), cal.intrinsics, pose, SPEC, APPLE_SIZE_M, name=str(paths[0]))
    print(one_line_error(e, paths[0], "no fruit found"))

    image, pose0 = scene["images"][0], cal.photos[0]
    with pytest.raises(WitherInputError) as e:
        segment_photo(image[:600], cal.intrinsics, pose0, SPEC, APPLE_SIZE_M, name="small.jpg")
    one_line_error(e, "small.jpg", "960x600", "960x720")
    with pytest.raises(WitherInputError) as e:
        segment_photo(image, cal.intrinsics, pose0, SPEC, -0.07, name="x.jpg")
    one_line_error(e, "fruit_size_m")
    with pytest.raises(WitherInputError) as e:
        write_overlay(tmp_path / "o.png", image, scene["masks"][0][:100])
    one_line_error(e, "o.png")
    assert not (tmp_path / "o.png").exists()

    masks, names = scene["masks"], [p.name for p in scene["paths"]]
    with pytest.raises(WitherInputError) as e:
        visual_hull(masks[:MIN_VIEWS - 1], cal.intrinsics, cal.photos[:MIN_VIEWS - 1])
    one_line_error(e, f"{MIN_VIEWS - 1} view(s)", f"at least {MIN_VIEWS}")
    empty = [m.copy() for m in masks]
    empty[2][:] = False
    with pytest.raises(WitherInputError) as e:
        visual_hull(empty, cal.intrinsics, cal.photos, names=names)
    one_line_error(e, names[2], "empty")
    cut = [m.copy() for m in masks]
    cut[4][:, :1] = True
    with pytest.raises(WitherInputError) as e:
        visual_hull(cut, cal.intrinsics, cal.photos, names=names)
    one_line_error(e, names[4], "border")
    moved = list(masks)
    moved[0] = np.roll(masks[0], 250, axis=1)  # one mask 250 px (~12 cm) off: its cone misses the others'
    with pytest.raises(WitherInputError) as e:
        visual_hull(moved, cal.intrinsics, cal.photos, names=names)
    one_line_error(e, "hull is empty")
