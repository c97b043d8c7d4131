"""The fit views' size from the fruit's size in the photos (`fitting.photos.fit_px`, issue 29)."""

import numpy as np
import pytest

import fitting
from fitting.photos import FIT_PX_LIMIT, Intrinsics, PhotoPose, fit_px, fit_view
from wither_jax import WitherInputError


def _disc(width, height, cx, cy, r):
    yy, xx = np.mgrid[0:height, 0:width] + 0.5
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


INTR = Intrinsics(1024, 768, 1200.0, 1200.0, 511.5, 383.5)


def test_size_is_the_largest_crop_at_the_photos_resolution():
    """Discs of radius 60 and 90 px: crops of (2 r) (1 + 2 x 0.25) source px (180 and 270 px
    with the default margin); the size is the largest, rounded up to a multiple of 16, and a
    fit view of that size samples the photo at (about) one fit pixel per photo pixel."""
    masks = [_disc(1024, 768, 400.0, 300.0, 60.0), _disc(1024, 768, 600.0, 400.0, 90.0)]
    size, why = fit_px(masks, INTR)
    assert why["crop_side_src_px"]["max"] == pytest.approx(270.0, abs=1.0)
    assert why["crop_side_src_px"]["min"] == pytest.approx(180.0, abs=1.0)
    assert size == 272 and not why["capped"] and why["wanted_px"] == 272
    pose = PhotoPose("p.png", np.eye(3), np.array([0.0, 0.0, 0.5]), 0.1, 40)
    cam, small = fit_view(masks[1], INTR, pose, size=size)
    # One fit pixel is (crop side / size) photo pixels: the disc's area in fit pixels is its
    # area in photo pixels over that squared.
    scale = why["crop_side_src_px"]["max"] / size
    assert small.sum() == pytest.approx(masks[1].sum() / scale**2, rel=0.01)
    assert 0.98 < scale <= 1.0


def test_a_fit_view_keeps_the_outline_where_it_is():
    """A disc sampled at the photo's pixel centres (an unbiased mask: its pixel count is the
    disc's area to -0.001 +- 0.007 %), cut into 128 px fit views: over 24 discs of radius 60-90 px
    at random places, the fit views' mean area is the disc's within 0.15 %. Measured: +0.088 +-
    0.039 %, where 4 x 4 samples with the ties at 1/2 kept gave +0.39 % (~0.08 px of dilation).
    What is left is not the sampling (the same with 1, 3, 9 or 15 samples a side) but the crop's
    grid, anchored to the mask's bounding box: with its centre jittered by +-0.5 px and its side
    by +-1 %, 48 discs gave -0.011 +- 0.020 %. An even count of samples is refused."""
    from fitting.photos._photos import _crop_box

    rng = np.random.default_rng(1)
    pose = PhotoPose("p.png", np.eye(3), np.array([0.0, 0.0, 0.5]), 0.1, 40)
    errors = []
    for _ in range(24):
        r, cx, cy = rng.uniform(60, 90), rng.uniform(400, 600), rng.uniform(300, 450)
        mask = _disc(1024, 768, cx, cy, r)
        _, small = fit_view(mask, INTR, pose, size=128)
        side = _crop_box(mask, INTR, 0.25)[2]
        errors.append(small.sum() / (np.pi * (r * 128 / side) ** 2) - 1)
    print(f"area error {np.mean(errors):+.4%} +- {np.std(errors) / np.sqrt(len(errors)):.4%}")
    assert abs(np.mean(errors)) < 1.5e-3
    with pytest.raises(WitherInputError, match="supersample must be an odd"):
        fit_view(mask, INTR, pose, size=128, supersample=4)


def test_a_coverage_view_keeps_what_the_photo_says_below_a_view_pixel():
    """A disc's exact coverage (8 x 8 samples a photo pixel), cut into 128 px views: the coverage
    view's area is the disc's to within hundredths of a percent, disc by disc, where the hard view's
    (the same coverage above 1/2) scatters by its pixels. Over 24 discs of radius 60-90 px measured:
    coverage -0.017 % (sd 0.039 %), hard +0.050 % (sd 0.218 %)."""
    from fitting.photos import fit_view_coverage
    from fitting.photos._photos import _crop_box

    rng = np.random.default_rng(1)
    pose = PhotoPose("p.png", np.eye(3), np.array([0.0, 0.0, 0.5]), 0.1, 40)
    soft, hard = [], []
    for _ in range(24):
        r, cx, cy = rng.uniform(60, 90), rng.uniform(400, 600), rng.uniform(300, 450)
        k, y0, x0, n = 8, int(cy - r - 3), int(cx - r - 3), int(2 * r + 7)
        gx, gy = np.meshgrid(x0 + (np.arange(n * k) + 0.5) / k, y0 + (np.arange(n * k) + 0.5) / k)
        cover = np.zeros((768, 1024), np.float32)
        cover[y0:y0 + n, x0:x0 + n] = (np.hypot(gx - cx, gy - cy) < r).reshape(n, k, n, k).mean(axis=(1, 3))
        true = np.pi * (r * 128 / _crop_box(cover > 0.5, INTR, 0.25)[2]) ** 2
        _, view = fit_view_coverage(cover, INTR, pose, size=128)
        _, view_hard = fit_view(cover > 0.5, INTR, pose, size=128)
        soft.append(view.sum() / true - 1)
        hard.append(view_hard.sum() / true - 1)
    assert abs(np.mean(soft)) < 5e-4 and np.std(soft) < 8e-4, (np.mean(soft), np.std(soft))
    assert np.std(hard) > 1e-3, np.std(hard)
    with pytest.raises(WitherInputError, match="coverage of floats"):
        fit_view_coverage(cover * 2, INTR, pose, size=128)
    mask = cover > 0.5  # a mask as integers (a PNG's 0 / 255) is the same mask
    np.testing.assert_array_equal(fit_view_coverage(mask.astype(np.uint8) * 255, INTR, pose, size=128)[1],
                                  fit_view_coverage(mask, INTR, pose, size=128)[1])


def test_size_is_capped():
    masks = [_disc(2048, 1536, 1000.0, 700.0, 400.0)]
    intr = Intrinsics(2048, 1536, 2400.0, 2400.0, 1023.5, 767.5)
    size, why = fit_px(masks, intr)
    assert size == FIT_PX_LIMIT and why["capped"] and why["wanted_px"] > FIT_PX_LIMIT
    assert fit_px(masks, intr, limit=320)[0] == 320


def test_empty_masks_are_refused():
    with pytest.raises(WitherInputError, match="every mask is empty"):
        fit_px([np.zeros((768, 1024), bool)], INTR)


def test_photo_observations_take_auto(monkeypatch):
    """``size="auto"`` is `fit_px` of the masks (every view at one size)."""
    seen = {}

    def fake_fit_view(mask, intrinsics, pose, *, size, margin, name):
        seen[name] = size
        return fitting.silhouettes.camera_from_description(1.0, 0.0, 0.0, 0.5, size, size, name=name), np.zeros((size, size))

    monkeypatch.setattr(fitting.photos._photos, "fit_view_coverage", fake_fit_view)
    masks = [_disc(1024, 768, 400.0, 300.0, 60.0), _disc(1024, 768, 600.0, 400.0, 90.0)]
    table = fitting.photos.PhotoTable(paths=("a.png", "b.png"), times_s=(0.0, 0.0), source="t.csv")
    fitting.photos.photo_observations(table, INTR, [None, None], masks, size="auto")
    assert set(seen.values()) == {272}
