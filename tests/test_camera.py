import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from data_synthetic.pyrender_masks import pyrender_camera, render_color, render_mask
from fitting import Camera, look_at, orbit_cameras
from fitting.silhouettes import camera_from_description, project
from wither_jax._errors import WitherInputError

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False


def test_projection_matches_pyrender_matrix():
    cam = camera_from_description(2.5, 25.0, 40.0, 0.7, 160, 96, target=(0.1, -0.2, 0.3))
    pcam, pose = pyrender_camera(cam)
    P = pcam.get_projection_matrix(cam.width, cam.height)
    np.testing.assert_allclose(np.asarray(cam.projection_matrix()), P, rtol=1e-12, atol=1e-12)
    pts = np.random.default_rng(0).normal(scale=0.5, size=(50, 3)) + [0.1, -0.2, 0.3]
    clip = (P @ np.linalg.inv(pose) @ np.c_[pts, np.ones(50)].T).T
    ndc = clip[:, :3] / clip[:, 3:]
    # OpenGL viewport transform, then flip rows (pyrender returns images top row first).
    expected = np.c_[(ndc[:, 0] + 1) / 2 * cam.width, (1 - ndc[:, 1]) / 2 * cam.height]
    pix, depth = project(cam, pts)
    np.testing.assert_allclose(np.asarray(pix), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(depth), clip[:, 3], rtol=1e-12)


def test_projection_matches_pyrender_render():
    # An off-centre sphere on a non-square image: the rendered mask's centroid
    # and the rendered depth agree with `project`.
    cam = camera_from_description(3.0, 10.0, -30.0, 0.9, 120, 80)
    centre = np.array([0.35, 0.2, -0.1])
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.15)
    mesh.apply_translation(centre)
    mask = render_mask(mesh, cam)
    rows, cols = np.nonzero(mask)
    pix, depth = project(cam, centre)
    # A sphere's image is an ellipse whose centre is near (not at) the projected centre; small here.
    assert abs(cols.mean() + 0.5 - float(pix[0])) < 0.3
    assert abs(rows.mean() + 0.5 - float(pix[1])) < 0.3
    rgb, zbuf = render_color([(mesh, np.eye(4))], cam)
    nearest = np.asarray(project(cam, mesh.vertices)[1]).min()
    assert abs(zbuf[zbuf > 0].min() - nearest) < 2e-3


def test_look_at_and_orbit():
    pose = np.asarray(look_at([1.0, 2.0, 3.0], [0.0, 0.5, 0.0]))
    R = pose[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    cams = orbit_cameras(6, 2.0, 30.0, 0.6, 64, 48, target=(0.0, 0.1, 0.0))
    assert [c.name for c in cams] == [f"view_{k:03d}" for k in range(6)]
    for c in cams:
        pix, depth = project(c, [0.0, 0.1, 0.0])
        np.testing.assert_allclose(np.asarray(pix), [32.0, 24.0], atol=1e-9)
        assert float(depth) == pytest.approx(2.0)
        assert np.asarray(c.pose)[1, 3] == pytest.approx(0.1 + 2.0 * np.sin(np.radians(30)))
    # azimuth 90 is a right-handed quarter turn about +y: from +z to +x.
    c = camera_from_description(2.0, 0.0, 90.0, 0.6, 64, 48)
    np.testing.assert_allclose(np.asarray(c.pose)[:3, 3], [2.0, 0.0, 0.0], atol=1e-12)


def test_project_is_jittable_and_differentiable():
    cam = camera_from_description(2.0, 10.0, 20.0, 0.6, 64, 48)
    f = jax.jit(lambda p, c: jnp.sum(project(c, p)[0]))
    g = jax.grad(f)(jnp.ones(3) * 0.1, cam)
    assert np.all(np.isfinite(np.asarray(g)))
    # A point on the eye plane: finite, not NaN.
    assert np.all(np.isfinite(np.asarray(jax.grad(f)(jnp.asarray(cam.pose[:3, 3]), cam))))


@pytest.mark.parametrize(
    "kwargs",
    [dict(width=0), dict(height=2.5), dict(yfov=0.0), dict(yfov=4.0), dict(znear=0.0), dict(zfar=0.01),
     dict(pose=np.eye(3)), dict(name=""), dict(principal_offset=(0.1, 0.2, 0.3)), dict(principal_offset=(np.nan, 0.0))],
)
def test_bad_camera(kwargs):
    base = dict(name="c", width=32, height=32, yfov=0.5, pose=np.eye(4), znear=0.05, zfar=10.0)
    with pytest.raises(WitherInputError):
        Camera(**{**base, **kwargs})


def test_bad_descriptions():
    with pytest.raises(WitherInputError):
        camera_from_description(-1.0, 0.0, 0.0, 0.5, 32, 32)
    with pytest.raises(WitherInputError):
        camera_from_description(1.0, 90.0, 0.0, 0.5, 32, 32)
    with pytest.raises(WitherInputError):
        orbit_cameras(0, 1.0, 0.0, 0.5, 32, 32)
    with pytest.raises(WitherInputError):
        look_at([0.0, 1.0, 0.0], [0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0])


def test_principal_offset_shifts_the_projection_as_pyrender_intrinsics():
    """A principal offset (ox, oy) moves every projected point by exactly (ox, oy) px, and the
    projection matrix is pyrender's `IntrinsicsCamera` with cx = W/2 + ox, cy = H/2 + oy
    (pyrender takes cx, cy in the ``pixels`` convention, not OpenCV's)."""
    import dataclasses

    import pyrender

    cam = camera_from_description(2.5, 25.0, 40.0, 0.7, 160, 96, target=(0.1, -0.2, 0.3))
    shifted = dataclasses.replace(cam, principal_offset=(0.37, -1.25))
    pts = np.random.default_rng(1).normal(scale=0.5, size=(20, 3)) + [0.1, -0.2, 0.3]
    np.testing.assert_allclose(np.asarray(project(shifted, pts)[0]) - np.asarray(project(cam, pts)[0]),
                               np.broadcast_to([0.37, -1.25], (20, 2)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(shifted.principal_point()), [80.37, 46.75], rtol=0, atol=1e-12)
    f = float(cam.focal_px())
    ref = pyrender.IntrinsicsCamera(f, f, 80.37, 46.75, znear=float(cam.znear), zfar=float(cam.zfar))
    np.testing.assert_allclose(np.asarray(shifted.projection_matrix()), ref.get_projection_matrix(160, 96), rtol=1e-12, atol=1e-12)
    # ... whose viewport transform lands where `project` does.
    P = ref.get_projection_matrix(160, 96)
    clip = (P @ np.linalg.inv(np.asarray(shifted.pose)) @ np.c_[pts, np.ones(20)].T).T
    ndc = clip[:, :2] / clip[:, 3:]
    np.testing.assert_allclose(np.c_[(ndc[:, 0] + 1) / 2 * 160, (1 - ndc[:, 1]) / 2 * 96], np.asarray(project(shifted, pts)[0]),
                               rtol=0, atol=1e-9)


def test_pixel_conventions_round_trip():
    from fitting.silhouettes._camera import opencv_to_pixels, opengl_to_pixels, pixels_to_opencv, pixels_to_opengl

    pts = np.random.default_rng(2).uniform(-5, 70, size=(7, 2))
    np.testing.assert_allclose(np.asarray(pixels_to_opencv(opencv_to_pixels(pts))), pts, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(pixels_to_opengl(opengl_to_pixels(pts, 48), 48)), pts, rtol=0, atol=1e-12)
    # The centre of pixel (row 2, column 5) of a 48-high image in each convention.
    np.testing.assert_allclose(np.asarray(opencv_to_pixels([5.0, 2.0])), [5.5, 2.5], rtol=0, atol=0)
    np.testing.assert_allclose(np.asarray(pixels_to_opengl([5.5, 2.5], 48)), [5.5, 45.5], rtol=0, atol=0)


def test_pixel_conventions_bad_inputs(without_typecheck):
    from fitting.silhouettes._camera import opencv_to_pixels, opengl_to_pixels

    with pytest.raises(WitherInputError, match="shape"):
        opencv_to_pixels(np.zeros((3, 3)))
    with pytest.raises(WitherInputError, match="height"):
        opengl_to_pixels(np.zeros((7, 2)), 0)


def test_opencv_pinhole_lands_on_the_same_pixel():
    """A point projected by an OpenCV pinhole written out by hand -- u = K (R X + t), pixel centres
    at integers, y down -- lands, after `opencv_to_pixels`, where `project` puts it with the camera
    `camera_from_opencv` builds, to 1e-9 px; `camera_to_opencv` gives K, R, t back."""
    from fitting.silhouettes._camera import camera_from_opencv, camera_to_opencv, opencv_to_pixels

    W, H = 640, 480
    fx = fy = 512.3
    cx, cy = 318.7, 243.2  # OpenCV's convention: a centred principal point would be (319.5, 239.5)
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    a, b = 0.3, -0.2  # R = Rz(a) Rx(b)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    R, t = Rz @ Rx, np.array([0.05, -0.02, 0.6])
    X = np.random.default_rng(3).normal(scale=0.08, size=(25, 3))
    Xc = X @ R.T + t  # OpenCV camera axes: z forward
    assert np.all(Xc[:, 2] > 0)
    u = np.c_[fx * Xc[:, 0] / Xc[:, 2] + cx, fy * Xc[:, 1] / Xc[:, 2] + cy]

    cam = camera_from_opencv(K, W, H, R, t, name="cv")
    pix, depth = project(cam, X)
    np.testing.assert_allclose(np.asarray(pix), np.asarray(opencv_to_pixels(u)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(depth), Xc[:, 2], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(cam.principal_offset), [cx + 0.5 - W / 2, cy + 0.5 - H / 2], rtol=0, atol=1e-12)
    K2, R2, t2 = camera_to_opencv(cam)
    np.testing.assert_allclose(K2, K, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(R2, R, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t2, t, rtol=0, atol=1e-12)
    # And the other way: an orbit camera through OpenCV and back.
    orbit = camera_from_description(2.0, 20.0, 30.0, 0.7, 64, 48)
    back = camera_from_opencv(*camera_to_opencv(orbit)[:1], 64, 48, *camera_to_opencv(orbit)[1:])
    np.testing.assert_allclose(np.asarray(back.pose), np.asarray(orbit.pose), rtol=0, atol=1e-12)
    assert float(back.yfov) == pytest.approx(float(orbit.yfov), abs=1e-14)


@pytest.mark.parametrize("K, match", [
    (np.diag([500.0, 510.0, 1.0]), "square pixels"),
    (np.array([[500.0, 1.0, 0.0], [0.0, 500.0, 0.0], [0.0, 0.0, 1.0]]), "square pixels"),
    (np.diag([-500.0, -500.0, 1.0]), "positive"),
    (np.eye(2), "3x3"),
])
def test_bad_opencv_intrinsics(K, match, without_typecheck):
    from fitting.silhouettes._camera import camera_from_opencv

    with pytest.raises(WitherInputError, match=match):
        camera_from_opencv(K, 64, 48)
    with pytest.raises(WitherInputError, match="rotation"):
        camera_from_opencv(np.diag([500.0, 500.0, 1.0]), 64, 48, R=2 * np.eye(3))
