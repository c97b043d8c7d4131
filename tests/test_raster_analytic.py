"""The rasteriser against analytic coverage: a disc and a square facing the camera.

A flat shape in the plane z = 0 seen by a camera on the +z axis at distance 2 maps to
the image by a similarity written out here by hand, in the ``pixels`` convention
(top-left corner at 0, y down, pixel (i, j)'s centre at (j + 0.5, i + 0.5)):

    u = W / 2 + s x,   v = H / 2 - s y,   s = f / 2,   f = H / (2 tan(yfov / 2)),

so its image's centroid and area are known exactly. Compared: the hard mask (pixel
centres inside) and the soft contour silhouette read as a coverage (sum S, centroid
sum S p / sum S); the area as the outline's mean displacement ``(A - A_exact) / perimeter``
in pixels. Tolerance 0.05 px throughout (issue 14); each test says what it measured.
"""

import math

import numpy as np
import pytest

from fitting.silhouettes import camera_from_description, hard_silhouette, soft_silhouette

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False


SIZE = 160
YFOV = 0.6
F = 0.5 * SIZE / math.tan(0.5 * YFOV)  # focal length, px
S = F / 2.0  # px per world unit in the plane z = 0 (the camera is 2 away)
CAM = camera_from_description(2.0, 0.0, 0.0, YFOV, SIZE, SIZE)  # on +z, looking at the origin, +y up
PLACEMENTS = [(0.0, 0.0), (0.013, -0.021), (0.031, 0.017), (-0.027, 0.008)]  # world offsets: sub-pixel shifts


def _to_pixels(x, y):
    return 0.5 * SIZE + S * np.asarray(x), 0.5 * SIZE - S * np.asarray(y)


def _fan(outline, centre):
    """A triangle fan (vertices, faces) of a convex outline (n, 2) in z = 0, wound to face +z."""
    n = len(outline)
    v = np.r_[[[centre[0], centre[1], 0.0]], np.c_[outline, np.zeros(n)]]
    f = np.c_[np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n]
    return v, f


def _moments(img):
    """(area, centroid (x, y)) of a mask or coverage in the ``pixels`` convention."""
    img = np.asarray(img, np.float64)
    rows, cols = np.indices(img.shape)
    a = img.sum()
    return a, np.array([(img * (cols + 0.5)).sum() / a, (img * (rows + 0.5)).sum() / a])


def _disc(cx, cy, r=0.3, n=1024):
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return _fan(np.c_[cx + r * np.cos(t), cy + r * np.sin(t)], (cx, cy))


def _square(cx, cy, half=0.25, angle=math.radians(17.0)):
    c, s_ = math.cos(angle), math.sin(angle)
    corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]]) @ np.array([[c, s_], [-s_, c]])
    return _fan(corners + [cx, cy], (cx, cy))


def _errors(img, centre, area, perimeter):
    a, c = _moments(img)
    return np.abs(c - centre), (a - area) / perimeter


def _point_sampled(outline_world):
    """Pixel centres strictly inside a convex, counter-clockwise outline (world z = 0), by NumPy;
    and each centre's distance to the outline in px (to leave exact ties out of the comparison)."""
    rows, cols = np.indices((SIZE, SIZE))
    x, y = (cols + 0.5 - 0.5 * SIZE) / S, (0.5 * SIZE - (rows + 0.5)) / S
    a, b = outline_world, np.roll(outline_world, -1, axis=0)
    e = b - a
    cross = e[:, 0, None, None] * (y[None] - a[:, 1, None, None]) - e[:, 1, None, None] * (x[None] - a[:, 0, None, None])
    dist = np.abs(cross).min(axis=0) / np.linalg.norm(e, axis=1).max() * S
    return np.all(cross > 0, axis=0), dist


@pytest.mark.parametrize("shape", ["disc", "square"])
def test_centroid_and_area_match_the_analytic_coverage(shape):
    """Disc of radius 38.7 px (a 1024-gon) and a square of side 64.6 px turned 17 degrees, at four
    sub-pixel placements. The soft (sigma = 0.5 px^2) silhouette read as a coverage: centroid
    within 0.05 px of the analytic centre and outline within 0.05 px of the analytic one at every
    placement (measured at most: disc 0.0007 / 0.009 px, square 0.0003 / 0.010 px). The hard mask
    is point sampling: exactly the pixel centres inside the polygon (NumPy, above), whose lattice
    noise is its own -- centroid within 0.05 px at every placement (measured <= 0.028 px), outline
    within 0.05 px on average over the placements (measured per placement -0.023 ... +0.051 px,
    mean 0.020 px)."""
    outline_errors = []
    for cx, cy in PLACEMENTS:
        if shape == "disc":
            v, f = _disc(cx, cy)
            r_px = 0.3 * S * math.cos(math.pi / 1024)  # the 1024-gon's apothem
            area = 0.5 * 1024 * (0.3 * S) ** 2 * math.sin(2 * math.pi / 1024)
            perimeter = 2 * 1024 * r_px * math.tan(math.pi / 1024)
        else:
            v, f = _square(cx, cy)
            area, perimeter = (0.5 * S) ** 2, 4 * 0.5 * S
        centre = np.array(_to_pixels(cx, cy))
        hard = np.asarray(hard_silhouette(v, f, CAM))
        soft = np.asarray(soft_silhouette(v, f, CAM, sigma=0.5))
        expected, dist = _point_sampled(v[1:, :2])
        far = dist > 1e-9
        np.testing.assert_array_equal(hard[far], expected[far])
        dc, dr = _errors(soft, centre, area, perimeter)
        assert np.all(dc <= 0.05) and abs(dr) <= 0.05, (shape, "soft", (cx, cy), dc, dr)
        dc, dr = _errors(hard, centre, area, perimeter)
        assert np.all(dc <= 0.05), (shape, "hard", (cx, cy), dc)
        outline_errors.append(dr)
    assert abs(np.mean(outline_errors)) <= 0.05, outline_errors


def test_no_holes_on_shared_edges():
    """A disc centred on a pixel corner: its fan's diagonal spokes run exactly through pixel
    centres. Both faces of a shared edge must not reject such a centre (before the watertight
    edge function, 8 pixels inside the disc were holes, in the hard and the soft silhouette)."""
    v, f = _disc(0.0, 0.0)
    rows, cols = np.indices((SIZE, SIZE))
    inner = np.hypot(cols + 0.5 - 0.5 * SIZE, rows + 0.5 - 0.5 * SIZE) < 0.3 * S - 2
    assert np.asarray(hard_silhouette(v, f, CAM))[inner].all()
    assert np.asarray(soft_silhouette(v, f, CAM, sigma=0.5))[inner].min() > 0.99


def test_pixel_centres_at_half_integers():
    """The +0.5 convention, exactly: an axis-aligned square whose edges lie 0.49 px / 0.51 px
    from pixel centres keeps exactly the pixel centres inside it (a convention off by 0.5 px,
    or y flipped, would lose or gain whole columns and rows)."""
    # Edges in pixels: x from 40.01 to 100.99, y (down) from 30.99 to 71.01 -- centres at k + 0.5.
    x0, x1, y0, y1 = 40.01, 100.99, 30.99, 71.01
    to_world = lambda u, w: ((u - 0.5 * SIZE) / S, (0.5 * SIZE - w) / S)  # noqa: E731
    corners = np.array([to_world(x0, y1), to_world(x1, y1), to_world(x1, y0), to_world(x0, y0)])
    v, f = _fan(corners, corners.mean(axis=0))
    hard = np.asarray(hard_silhouette(v, f, CAM))
    rows, cols = np.indices(hard.shape)
    expected = (cols + 0.5 > x0) & (cols + 0.5 < x1) & (rows + 0.5 > y0) & (rows + 0.5 < y1)
    np.testing.assert_array_equal(hard, expected)
    assert hard.sum() == 61 * 40  # columns 40 ... 100 (centres 40.5 ... 100.5), rows 31 ... 70
