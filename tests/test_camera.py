import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from _pyrender_utils import pyrender_camera, render_color, render_mask
from fitting import Camera, camera_from_description, look_at, orbit_cameras, project
from wither_jax._errors import WitherInputError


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
     dict(pose=np.eye(3)), dict(name="")],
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
