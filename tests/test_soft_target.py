"""`fitting.silhouettes.soft_target`: the observed mask drawn with the contour rasteriser's blur profile.

Checked against the analytic soft disc ``sigmoid(+-(|p - c| - R)^2 / sigma)``, the
profile the rasteriser gives a circle's silhouette: a least-squares fit of the
radius to the binary mask lands inside the circle (the blur's own misfit has
more pixels outside a convex outline than inside), to the soft target it does not.
"""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from fitting.silhouettes import soft_target

H = 128
YY, XX = np.mgrid[0:H, 0:H] + 0.5
RR = np.hypot(XX - 64.2, YY - 63.7)  # an off-grid centre


def _soft_disc(r, sigma=1.0):
    d = RR - r
    z = -np.sign(d) * d * d / sigma
    return 0.5 * (1 + np.tanh(0.5 * z))


def _fitted_radius(target, radius):
    res = minimize_scalar(lambda r: np.sum((_soft_disc(r) - target) ** 2), bounds=(radius - 2, radius + 2),
                          method="bounded", options={"xatol": 1e-6})
    return res.x


@pytest.mark.parametrize("radius", [6.0, 12.0, 30.0])
def test_radius_fit_is_unbiased_against_the_soft_target(radius):
    mask = RR < radius
    binary = _fitted_radius(mask.astype(float), radius) - radius
    soft = _fitted_radius(soft_target(mask, 1.0), radius) - radius
    assert binary < -0.15, binary  # measured -0.37, -0.26, -0.18 px
    assert abs(soft) < 0.02, soft  # measured < 0.01 px


def test_profile_matches_the_exact_one_on_average_and_keeps_the_mask():
    mask = RR < 30.0
    t = soft_target(mask, 1.0)
    np.testing.assert_array_equal(t > 0.5, mask)
    band = np.abs(RR - 30.0) < 2
    diff = (t - _soft_disc(30.0))[band]
    assert abs(diff.mean()) < 0.005 and np.abs(diff).mean() < 0.08, (diff.mean(), np.abs(diff).mean())
    assert np.all((t >= 0) & (t <= 1))


def test_straight_edge_between_pixel_rows_is_exact():
    # edge at y = 40 (between rows 39 and 40): pixel centres sit at 0.5, 1.5, ... from it;
    # like the rasteriser, exactly 0 / 1 beyond sqrt(CUTOFF * sigma)
    from fitting.silhouettes._raster import CUTOFF

    mask = np.zeros((64, 32), bool)
    mask[:40] = True
    d = (YY[:64, :32] - 40.0)
    exact = 0.5 * (1 + np.tanh(0.5 * (-np.sign(d) * d * d / 2.0)))
    exact = np.where(d * d > CUTOFF * 2.0, mask, exact)
    np.testing.assert_allclose(soft_target(mask, 2.0), exact, rtol=0, atol=1e-12)


def _disc_coverage(r, k=16):
    """Each pixel's covered fraction of the disc of radius r about (64.2, 63.7), by k x k samples."""
    g = (np.arange(H * k) + 0.5) / k
    gx, gy = np.meshgrid(g, g)
    return (np.hypot(gx - 64.2, gy - 63.7) < r).reshape(H, k, H, k).mean(axis=(1, 3))


@pytest.mark.parametrize("radius", [6.0, 12.0, 30.0])
def test_coverage_target_follows_the_outline_below_a_pixel(radius):
    """From a coverage image the target's outline moves with the disc's radius by hundredths of a
    pixel, where a bool mask's moves in whole-pixel steps: the fitted radius over ten radii a tenth
    of a pixel apart, its error's spread and mean (measured: binary sd 0.023 / 0.022 / 0.014 px,
    coverage sd 0.0009 / 0.0006 / 0.0003 px, mean +0.010 / +0.005 / +0.002 px). The mean's bound is
    the tangent-line distance's own error on a circle, t^2 / 2r for a foot at most t = 1/2 px from
    the nearest edge pixel's centre: 1 / (8 r)."""
    err_binary, err_cover = [], []
    for dr in np.arange(10) / 10:
        r = radius + dr
        cover = _disc_coverage(r)
        err_binary.append(_fitted_radius(soft_target(cover > 0.5, 1.0), r) - r)
        err_cover.append(_fitted_radius(soft_target(cover > 0.5, 1.0, cover), r) - r)
    assert np.std(err_binary) > 0.01, err_binary
    assert np.std(err_cover) < 0.002, err_cover
    assert abs(np.mean(err_cover)) < 1 / (8 * radius), err_cover


def test_coverage_distance_is_exact_on_a_straight_edge():
    """An edge along the pixel grid, at a fraction of a pixel: each centre's distance exactly, out to
    ``near_px``; beyond, the pixel-centre distance of the hard mask."""
    from fitting.silhouettes._loss import coverage_outline_distance, outline_distance

    edge = 40.37
    cover = np.clip(edge - np.arange(64), 0.0, 1.0)[:, None] * np.ones((64, 32))  # rows covered up to y = 40.37
    d = coverage_outline_distance(cover, near_px=6.0)
    near = outline_distance(cover > 0.5) <= 6.0
    np.testing.assert_allclose(d[near], np.abs(YY[:64, :32] - edge)[near], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(d[~near], outline_distance(cover > 0.5)[~near])


def test_coverage_target_keeps_the_mask_and_refuses_a_coverage_that_disagrees():
    cover = _disc_coverage(20.3)
    t = soft_target(cover > 0.5, 1.0, cover)
    np.testing.assert_array_equal(t > 0.5, cover > 0.5)
    assert np.all((t >= 0) & (t <= 1))
    from wither_jax import WitherInputError

    with pytest.raises(WitherInputError, match="coverage"):
        soft_target(cover > 0.4, 1.0, cover)
