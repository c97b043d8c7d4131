"""From photos of a fruit on the printed board to a rest mesh: calibration from the files alone,
segmentation (`fitting.segment_photo`) against the true silhouettes, the visual hull
(`fitting.visual_hull`) against the true volume, and the refusals.

The photos (data_synthetic/board_photos.py): the textured packaged apple (`wither_jax.fruit_files`), shaded by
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
from fitting import BoardSpec, calibrate, segment_photo, visual_hull
from fitting.photos import MIN_VIEWS, read_photo, undistort, write_overlay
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
    0.994-0.997, mean outline distance 0.13-0.27 px, area +0.0 to +0.3 %; GrabCut's outline
    alone (``rim_alpha=False``) ran ~1 px wide (IoU 0.958-0.985, mean 0.5-1.7 px, area +1.1 to
    +5.7 %: it gives the rim's mixed pixels, and thin dark strips of the board beside them, to the
    fruit). The rim step was developed on these photos; on two other seeds' photos (not tested
    here) it took the area bias from +3.6 / +3.2 % to +0.9 / +0.5 %, the mean outline distance
    from 1.5 / 1.2 px to 0.6 / 0.4 px. Dropping background colours (`_drop_background_colours`) changed
    little here (it was +0.12 to +0.33 % in area before) and most on the photo-fit test's photos.
    Asserted with room over seed 0's numbers."""
    ious, mean_px, worst_px, area = [], [], [], []
    for p, m, t in zip(scene["paths"], scene["masks"], scene["true_masks"]):
        iou = (m & t).sum() / (m | t).sum()
        to_true = cv2.distanceTransform((~_outline(t)).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        d = to_true[_outline(m)]
        ious.append(iou)
        mean_px.append(d.mean())
        worst_px.append(d.max())
        area.append(m.sum() / t.sum() - 1)
        print(f"{p.name}: IoU {iou:.4f}, outline distance mean {d.mean():.2f} px, 95 % {np.percentile(d, 95):.1f} px, "
              f"max {d.max():.1f} px, area {m.sum() / t.sum() - 1:+.1%}")
    print(f"segmentation: {scene['seg_seconds']:.2f} s a photo ({scene['images'][0].shape[1]}x{scene['images'][0].shape[0]})")
    assert min(ious) > 0.99
    assert max(mean_px) < 0.5
    assert max(worst_px) < 10
    assert max(np.abs(area)) < 0.005

    overlay = write_overlay(tmp_path / "masks" / "photo_00.png", scene["images"][0], scene["masks"][0])
    assert sorted(x.name for x in overlay.parent.iterdir()) == ["photo_00.png"]  # no temporary file left
    drawn = np.asarray(Image.open(overlay).convert("RGB"))
    assert drawn.shape == scene["images"][0].shape
    mask = scene["masks"][0]
    away = ~cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert np.all(drawn[_outline(mask)] == (255, 40, 200))  # the outline is drawn ...
    assert np.array_equal(drawn[away], scene["images"][0][away])  # ... and the photo away from it left as it is


def _disc_on_board(limb, seed, overshoot, r=50.0, centre=(101.3, 98.6), n=200, ss=8, square=16):
    """A disc of radius ``r`` px (olive, its brightness falling to ``1 - limb`` at the rim as a lit
    sphere's does) on 16-px black and white squares, its pixels the mean of 8x8 samples (colours
    mixed in the image's values, as a renderer mixes them), noise 2/255; and GrabCut's kind of
    start, the true pixel mask grown by ``overshoot`` px."""
    yy, xx = (np.mgrid[0:n * ss, 0:n * ss] + 0.5) / ss
    rho = np.hypot(xx - centre[0], yy - centre[1])
    inside = rho < r
    shade = 1 - limb + limb * np.sqrt(np.clip(1 - (rho / r) ** 2, 0, 1))
    board = np.where(((xx // square + yy // square) % 2)[..., None] == 0, 200.0, 25.0) * np.ones(3)
    fine = np.where(inside[..., None], np.array([70.0, 65.0, 38.0]) * shade[..., None], board)
    image = fine.reshape(n, ss, n, ss, 3).mean(axis=(1, 3)) + np.random.default_rng(seed).normal(0, 2.0, (n, n, 3))
    cover = inside.reshape(n, ss, n, ss).mean(axis=(1, 3))
    grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * overshoot + 1,) * 2)
    start = cv2.dilate((cover >= 0.5).astype(np.uint8), grow)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8), start, np.pi * r**2, centre


def test_rim_coverage_from_colour_against_the_analytic_disc():
    """`_rim_alpha` (the rim pixels' coverage read from their colours, segment_photo's last step)
    on a disc of known area across black and white squares, from a start 4 px wide (+17 % in
    area; GrabCut's outline ran 1-5 px wide on the test photos; from the true pixels the
    result is the same to 0.01 %): flat-coloured, the outline
    comes back within 0.1 % in area (measured -0.08 / -0.09 % over two noise seeds, 0.02 px in
    radius) and 0.05 px in centroid (measured <= 0.023). With the brightness falling to 0.55 at the rim, the fruit's
    colour read 6-10 px inside is brighter than the rim's, so rim pixels before the dark squares
    read low: measured -0.68 / -0.76 % in area (0.2 px of radius, inwards; centroid <= 0.065 px);
    asserted as that offset."""
    from fitting.photos._segment import _rim_alpha

    for limb, bounds, off_px in ((0.0, (-0.002, 0.002), 0.05), (0.45, (-0.010, -0.004), 0.1)):
        for seed in (0, 1):
            image, mask, area, (cx, cy) = _disc_on_board(limb, seed, overshoot=4)
            assert mask.sum() / area - 1 > 0.15
            for _ in range(2):
                mask = _rim_alpha(image, mask)
            err = mask.sum() / area - 1
            v, u = np.nonzero(mask)
            print(f"limb {limb}, seed {seed}: area {err:+.3%}, centroid {u.mean() + 0.5 - cx:+.3f}, {v.mean() + 0.5 - cy:+.3f} px")
            assert bounds[0] < err < bounds[1]
            assert abs(u.mean() + 0.5 - cx) < off_px and abs(v.mean() + 0.5 - cy) < off_px


def test_runs_into_a_black_square_are_dropped_and_the_shaded_rim_kept():
    """`_drop_background_colours` (segment_photo's step before the rim's): GrabCut's mask ran into
    black squares beside a fruit's shaded side on the photo-fit test's photos (+4.6 % in area on
    the worst; benchmarks/RESULTS.md, "Photos to a fit"). Here a shaded disc of radius 50 px
    (brightness 0.55 at the rim, its colour there darker than the fruit's core) with a 10-px run
    into the squares around a third of its outline. After the step and segment_photo's pick (holes
    filled, the seed's component): every run pixel on a black square past the rim's mixed pixels
    is dropped, every disc pixel inside them is kept (the rim's own pixels are the next step's)."""
    from fitting.photos._segment import _drop_background_colours, _fill_and_pick

    for seed in (0, 1):
        image, start, _, (cx, cy) = _disc_on_board(0.45, seed, overshoot=0)
        v, u = np.mgrid[0:image.shape[0], 0:image.shape[1]] + 0.5
        rho, angle = np.hypot(u - cx, v - cy), np.arctan2(v - cy, u - cx)
        disc = start > 0
        run = ~disc & (rho < 60) & (np.abs(angle) < np.pi / 3)
        kept = _fill_and_pick(_drop_background_colours(image, disc | run, rho > 65), rho < 10)
        on_black = run & (image.mean(axis=-1) < 60) & (rho > 51.5) & (rho < 59)
        inner = rho < 49
        print(f"seed {seed}: run {run.sum()} px ({on_black.sum()} on black), kept {(kept & run).sum()} of the run's pixels, "
              f"dropped {(disc & ~kept).sum()} of the disc's")
        assert on_black.sum() > 300
        assert not (kept & on_black).any()
        assert kept[inner].all()


def test_visual_hull_volume(scene):
    """The hull from the segmented masks and calibrated cameras against the true apple's volume.

    The visual hull alone does not reach the issue's 3 % (the refined surface does:
    benchmarks/RESULTS.md, "Photos to a fit"). Measured (seed 0, 8 views): carved from the
    *true* silhouettes (same calibrated cameras) the hull is +5.7 % over the apple before
    smoothing, at 1.3, 1.0 and 0.7 mm voxels alike (the field is sub-voxel: resolution is not
    the limit); that is the visual hull's own excess with these views. Of it, 1.3 % is the
    apple's concavities (stem cavity, calyx: its convex hull is +1.3 %), which no silhouette
    shows; the rest are the wedges 8 cones leave, mostly on top (the highest camera is 60 degrees
    up: the hull stands 8 mm taller than the apple) and at the foot, where no camera sees under
    the fruit. Taubin smoothing (10 passes) rounds the cones' creases and takes off 0.8 % at the
    default ~1.3 mm voxels: +4.6 % from the true silhouettes, +4.8 % from the segmented masks
    (+7.5 % before the rim step). Asserted: the hull holds the apple, the excess stays under 8 %,
    and the masks add under 1 % to the true silhouettes' hull."""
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
    assert 0.0 < excess < 0.08
    assert abs(excess - ideal_excess) < 0.01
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


def test_segmentation_of_a_fruit_taller_than_stated(tmp_path):
    """A fruit given by its width alone is taken as tall as wide (`wither photos`' default when its
    height is unknown); the textured packaged pear is 52.5 mm wide and 90 mm tall, and in low views
    its neck pokes out of the "probable fruit" cylinder's top, where the segmentation may not call
    anything fruit: the masks were cut off there (issue 29: the pear's masks 2-3x noisier than the
    apple's, benchmarks/RESULTS.md). `segment_photo` grows the cylinder when the mask reaches its
    top; the masks must then match the true silhouettes (the pear alone through the same camera and
    lens, undistorted with the true camera) as well as the apple's do above. Measured (3 views at
    20-25 degrees): without the regrowth every photo was refused ("only 40-46 % of the region found
    differs in colour": the cut-off neck, in the certain background, made the fruit's colours common
    there); with the refusal off too, IoU 0.934-0.959, area -6.1 to -3.5 %. With it: IoU
    0.9953-0.9964, area +0.10 to +0.23 %. Asserted with the apple's bars above."""
    from data_synthetic.board_photos import hand_held_poses
    from fitting.photos._calibration import Intrinsics, PhotoPose

    fruit = fruit_on_board("pear", offset_m=(0.003, 0.002), turn_deg=20.0)
    poses = hand_held_poses(3, seed=5, distance=(0.40, 0.45), elevation_deg=(20.0, 25.0), aim_m=0.01)
    paths, truths, coverage = render_fruit_photos(tmp_path, SPEC, fruit, n=3, seed=5, backdrop_rgb=BACKDROP, poses=poses)
    width_only_m = 0.0525  # fruits.toml's diameter_m: no height given
    ious, area = [], []
    for p, tc, cover in zip(paths, truths, coverage):
        intr = Intrinsics(tc.width, tc.height, tc.fx, tc.fy, tc.cx, tc.cy, tc.k1, tc.k2)
        pose = PhotoPose(str(p), tc.rotation, tc.translation, 0.0, 0)
        m = segment_photo(undistort(read_photo(p), intr), intr, pose, SPEC, width_only_m, name=str(p))
        t = undistort(cover, intr) >= 0.5
        ious.append((m & t).sum() / (m | t).sum())
        area.append(m.sum() / t.sum() - 1)
        print(f"{p.name}: IoU {ious[-1]:.4f}, area {area[-1]:+.2%}")
    assert min(ious) > 0.99
    assert max(np.abs(area)) < 0.005
