"""Sobel normals, Oklab colour blending, dryness, spots, textures (no OpenGL)."""

import numpy as np
import pytest

from wither_jax import WitherInputError
from wither_jax.skin import OklabBlend, dryness, height_to_normals, load_textures, make_spots, oklab_to_srgb8, srgb_to_oklab
from wither_jax.skin._normals import decode_normals, encode_normals
from wither_jax.skin._textures import default_textures


def test_flat_height_map_gives_straight_up_normals():
    for gamma in (0.0, 1.0, 25.0):
        n = height_to_normals(np.full((32, 48), 0.7), gamma)
        np.testing.assert_array_equal(n, np.broadcast_to([0.0, 0.0, 1.0], n.shape))
    np.testing.assert_array_equal(decode_normals(encode_normals(np.array([[[0.0, 0.0, 1.0]]])))[..., 2] > 0.9999, True)


def test_sobel_normals_match_analytic_normals():
    # h = A sin(2 pi col / P) cos(2 pi row / Q): analytic slopes per texel; v (up) = -row.
    size, P, Q, A, gamma = 128, 64.0, 32.0, 3.0, 0.8
    row, col = np.mgrid[0:size, 0:size].astype(float)
    h = A * np.sin(2 * np.pi * col / P) * np.cos(2 * np.pi * row / Q)
    dh_dcol = A * 2 * np.pi / P * np.cos(2 * np.pi * col / P) * np.cos(2 * np.pi * row / Q)
    dh_drow = -A * 2 * np.pi / Q * np.sin(2 * np.pi * col / P) * np.sin(2 * np.pi * row / Q)
    exact = np.stack([-gamma * dh_dcol, gamma * dh_drow, np.ones_like(h)], -1)
    exact /= np.linalg.norm(exact, axis=-1, keepdims=True)
    n = height_to_normals(h, gamma)
    inner = (slice(2, -2), slice(2, -2))
    angle = np.degrees(np.arccos(np.clip(np.sum(n[inner] * exact[inner], -1), -1, 1)))
    # Sobel's truncation error ~ (2 pi / Q)^2 / 6 of the slope: < 2 degrees here (tolerance stated).
    assert angle.max() < 2.0, angle.max()
    assert np.median(angle) < 0.5
    # A linear ramp is exact, also at the wrapped u border.
    ramp = np.tile(np.arange(16.0), (8, 1)) * 0.0 + np.arange(8.0)[:, None] * -0.25
    np.testing.assert_allclose(height_to_normals(ramp, 2.0)[1:-1], np.broadcast_to(np.array([0, -0.5, 1]) / np.sqrt(1.25), (6, 16, 3)), atol=1e-6)


def test_gamma_per_texel_scales_the_relief():
    rng = np.random.default_rng(1)
    h = rng.random((32, 32))
    gamma = np.linspace(0, 5, 32)[None, :].repeat(32, 0)
    tilt = 1 - height_to_normals(h, gamma)[..., 2]
    assert np.all(tilt[:, 0] == 0) and tilt[:, -8:].mean() > tilt[:, 8:16].mean()


def test_fast_oklab_blend_matches_colour_science():
    import colour

    tex = default_textures()
    fresh = srgb_to_oklab(tex.fresh[:64, :64]).reshape(-1, 3)
    withered = srgb_to_oklab(tex.withered[:64, :64]).reshape(-1, 3)
    blend = OklabBlend(fresh, withered)
    from wither_jax.skin._colour import SRGB8Encoder

    enc = SRGB8Encoder()
    for t in (0.0, 0.3, 1.0):
        fast = enc(blend.linear_rgb(np.full(len(fresh), t, np.float32))).T
        lab = fresh + t * (withered - fresh)
        ref = np.clip(np.rint(255 * np.clip(colour.convert(lab.astype(np.float64), "Oklab", "sRGB"), 0, 1)), 0, 255)
        assert np.abs(fast.astype(int) - ref).max() <= 1
    np.testing.assert_array_equal(oklab_to_srgb8(srgb_to_oklab(tex.fresh[:8, :8])), tex.fresh[:8, :8])


def test_dryness_and_spots_are_monotone():
    phi = np.linspace(1.0, 0.5, 11)
    d = dryness(phi, 1.0, 0.2)
    assert d[0] == 0 and d[-1] == 1 and np.all(np.diff(d) >= 0)
    spots = make_spots(64, seed=3)
    cover = [spots.mask(np.full((64, 64), x)).mean() for x in (0.0, 0.5, 0.8, 1.0)]
    assert cover[0] == 0 and np.all(np.diff(cover) >= 0) and cover[-1] > 0.05
    again = make_spots(64, seed=3)
    np.testing.assert_array_equal(again.nearest, spots.nearest)


def test_bad_textures(tmp_path):
    tex = default_textures()
    import imageio.v3 as iio

    good = tmp_path / "fresh.png"
    iio.imwrite(good, tex.fresh)
    with pytest.raises(WitherInputError, match="withered texture not found"):
        load_textures(good, tmp_path / "missing.png")
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG not really")
    with pytest.raises(WitherInputError, match="cannot read withered texture"):
        load_textures(good, broken)
    t = load_textures(good, good, None)
    assert t.height.shape == (16, 16) and not t.height.any()
