"""Pinhole cameras in pyrender's convention, and the projection they rasterise with.

A `Camera` is what `pyrender.PerspectiveCamera(yfov, znear, zfar,
aspectRatio=width / height)` placed at `pose` in a scene and rendered by an
`OffscreenRenderer(width, height)` sees (with a `principal_offset`, what
`pyrender.IntrinsicsCamera(f, f, width / 2 + ox, height / 2 + oy)` sees):

- `pose` is camera-to-world (4x4), OpenGL axes: the camera looks down its own
  -z axis, +y is up in the image, +x is right.
- pixel coordinates have (0, 0) at the top-left corner of the image, x to the
  right, y down; the centre of pixel (row i, column j) is (j + 0.5, i + 0.5).
- `depth` is the distance along the viewing axis (-z in camera space), the
  quantity pyrender's depth buffer returns; points with depth <= 0 are behind
  the camera and their pixel coordinates are meaningless.
- the principal point (where the viewing axis meets the image) is at
  ``(width / 2 + ox, height / 2 + oy)``, ``(ox, oy) = principal_offset``
  (default 0: the image centre).

Three pixel conventions, kept apart (every function here says which it uses):

========== ===================== ========= ==================================
name       origin                y axis    centre of pixel (row i, column j)
========== ===================== ========= ==================================
``pixels`` top-left *corner*     down      ``(j + 0.5, i + 0.5)``  (this module)
``opencv`` top-left pixel centre down      ``(j, i)``
``opengl`` bottom-left *corner*  up        ``(j + 0.5, height - i - 0.5)``
========== ===================== ========= ==================================

``pixels`` is the coordinate frame of an image array read row by row from
the top (pyrender's output after its flip; pyrender's `IntrinsicsCamera`
takes ``cx, cy`` in it); ``opencv`` is the one OpenCV's calibration
(``cv2.calibrateCamera``, ``cv2.projectPoints``) reports ``K`` and points in;
``opengl`` is OpenGL's window coordinates (``gl_FragCoord``). Convert with
`opencv_to_pixels` / `pixels_to_opencv`, `opengl_to_pixels` /
`pixels_to_opengl`, and whole cameras with `camera_from_opencv` /
`camera_to_opencv`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from wither_jax import WitherInputError


def _is_concrete(*xs) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


class Camera(eqx.Module):
    """A perspective camera with square pixels (pyrender's `PerspectiveCamera`).

    Arguments:
        name: an identifier (used by the silhouette manifest).
        width, height: image size in pixels.
        yfov: vertical field of view, radians, in (0, pi).
        pose: 4x4 camera-to-world transform (OpenGL axes, looks down -z).
        znear, zfar: clipping planes, 0 < znear < zfar.
        principal_offset: ``(ox, oy)``, pixels (``pixels`` convention: x right,
            y down): the principal point's shift from the image centre. A
            differentiable leaf (silhouette fits fit a correction to it).
    """

    name: str = eqx.field(static=True)
    width: int = eqx.field(static=True)
    height: int = eqx.field(static=True)
    yfov: Float[Array, ""]
    pose: Float[Array, "4 4"]
    znear: Float[Array, ""]
    zfar: Float[Array, ""]
    principal_offset: Float[Array, "2"]

    def __init__(self, name, width, height, yfov, pose, znear=0.05, zfar=100.0, principal_offset=(0.0, 0.0)):
        if not isinstance(name, str) or not name:
            raise WitherInputError(f"camera name must be a non-empty string, got {name!r}")
        for label, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
                raise WitherInputError(f"camera {name!r}: {label} must be a positive integer, got {v!r}")
        self.name = name
        self.width = int(width)
        self.height = int(height)
        self.yfov = jnp.asarray(yfov, dtype=float)
        self.pose = jnp.asarray(pose, dtype=float)
        self.znear = jnp.asarray(znear, dtype=float)
        self.zfar = jnp.asarray(zfar, dtype=float)
        self.principal_offset = jnp.asarray(principal_offset, dtype=float)
        if self.pose.shape != (4, 4):
            raise WitherInputError(f"camera {name!r}: pose must be 4x4, got shape {self.pose.shape}")
        if self.principal_offset.shape != (2,):
            raise WitherInputError(f"camera {name!r}: principal_offset must be 2 numbers (ox, oy), got shape "
                                   f"{self.principal_offset.shape}")
        if _is_concrete(self.principal_offset) and not np.all(np.isfinite(np.asarray(self.principal_offset))):
            raise WitherInputError(f"camera {name!r}: principal_offset has non-finite entries")
        if _is_concrete(self.yfov, self.pose, self.znear, self.zfar):
            if not 0.0 < float(self.yfov) < math.pi:
                raise WitherInputError(f"camera {name!r}: yfov must be in (0, pi) radians, got {float(self.yfov)}")
            if not 0.0 < float(self.znear) < float(self.zfar):
                raise WitherInputError(
                    f"camera {name!r}: need 0 < znear < zfar, got znear={float(self.znear)}, zfar={float(self.zfar)}"
                )
            if not np.all(np.isfinite(np.asarray(self.pose))):
                raise WitherInputError(f"camera {name!r}: pose has non-finite entries")

    @property
    def aspect(self) -> float:
        return self.width / self.height

    def focal_px(self) -> Float[Array, ""]:
        """Focal length in pixels (same along x and y: square pixels)."""
        return 0.5 * self.height / jnp.tan(0.5 * self.yfov)

    def principal_point(self) -> Float[Array, "2"]:
        """The principal point ``(cx, cy)`` in the ``pixels`` convention (top-left corner, y down)."""
        return jnp.array([0.5 * self.width, 0.5 * self.height]) + self.principal_offset

    def projection_matrix(self) -> Float[Array, "4 4"]:
        """The OpenGL projection matrix pyrender builds for this camera
        (`PerspectiveCamera`'s; with a principal offset, `IntrinsicsCamera`'s)."""
        t = jnp.tan(0.5 * self.yfov)
        n, f = self.znear, self.zfar
        zero = jnp.zeros_like(t)
        ox, oy = self.principal_offset[0], self.principal_offset[1]
        return jnp.array(
            [
                [1.0 / (self.aspect * t), zero, -2.0 * ox / self.width, zero],
                [zero, 1.0 / t, 2.0 * oy / self.height, zero],
                [zero, zero, (f + n) / (n - f), 2.0 * f * n / (n - f)],
                [zero, zero, -1.0 + zero, zero],
            ]
        )


def world_to_camera(camera: Camera, points: Float[ArrayLike, "*batch 3"] | Sequence) -> Float[Array, "*batch 3"]:
    """Express world points in the camera frame (OpenGL axes).

    Arguments:
        camera: the camera.
        points: world coordinates, shape (..., 3).

    Returns:
        Camera-frame coordinates, shape (..., 3); visible points have z < 0.
    """
    points = jnp.asarray(points)
    view = jnp.linalg.inv(camera.pose)  # pyrender inverts the pose too
    return points @ view[:3, :3].T + view[:3, 3]


def project(
    camera: Camera, points: Float[ArrayLike, "*batch 3"] | Sequence
) -> tuple[Float[Array, "*batch 2"], Float[Array, "*batch"]]:
    """Project world points to pixel coordinates, as pyrender rasterises them.

    Arguments:
        camera: the camera.
        points: world coordinates, shape (..., 3).

    Returns:
        `(pixels, depth)`: pixels (..., 2) as (x right, y down) with the image's
        top-left corner at (0, 0) and pixel centres at +0.5 (the ``pixels``
        convention), shifted by the camera's principal offset; depth (...,) the
        distance along the viewing axis (<= 0: behind the camera, and the pixel
        coordinates of such points are not meaningful).
    """
    pc = world_to_camera(camera, points)
    depth = -pc[..., 2]
    # Guard the division (double-where) so gradients stay finite at depth 0.
    tiny = 1e-12
    ok = jnp.abs(depth) > tiny
    safe = jnp.where(ok, depth, tiny)
    f = camera.focal_px()
    x = 0.5 * camera.width + camera.principal_offset[0] + f * pc[..., 0] / safe
    y = 0.5 * camera.height + camera.principal_offset[1] - f * pc[..., 1] / safe
    return jnp.stack([x, y], axis=-1), depth


def look_at(
    eye: Float[ArrayLike, "3"] | Sequence[float],
    target: Float[ArrayLike, "3"] | Sequence[float] = (0.0, 0.0, 0.0),
    up: Float[ArrayLike, "3"] | Sequence[float] = (0.0, 1.0, 0.0),
) -> Float[Array, "4 4"]:
    """Camera-to-world pose of a camera at `eye` looking at `target`.

    Arguments:
        eye: camera position.
        target: the point that lands on the image centre.
        up: world direction that appears as +y in the image (need not be
            orthogonal to the viewing direction, but must not be parallel).

    Returns:
        The 4x4 pose (OpenGL axes: the camera's -z points at the target).
    """
    eye, target, up = (jnp.asarray(v, dtype=float) for v in (eye, target, up))
    back = eye - target
    right = jnp.cross(up, back)
    if _is_concrete(back, right):
        if float(jnp.linalg.norm(back)) == 0.0:
            raise WitherInputError("look_at: eye and target coincide")
        if float(jnp.linalg.norm(right)) <= 1e-9 * float(jnp.linalg.norm(back) * jnp.linalg.norm(up)):
            raise WitherInputError("look_at: up is parallel to the viewing direction; choose another up")
    z = back / jnp.linalg.norm(back)
    x = right / jnp.linalg.norm(right)
    y = jnp.cross(z, x)
    pose = jnp.eye(4, dtype=z.dtype)
    pose = pose.at[:3, 0].set(x).at[:3, 1].set(y).at[:3, 2].set(z).at[:3, 3].set(eye)
    return pose


def _orbit_eye(distance, elevation_deg, azimuth_deg, target, up):
    """Eye position on a sphere around `target`; azimuth 0 faces along the
    world axis +z (or +x when `up` is parallel to z), azimuth 90 is a
    right-handed quarter turn about `up` (for up=+y: +x)."""
    up = np.asarray(up, dtype=float)
    up = up / np.linalg.norm(up)
    ref = np.array([0.0, 0.0, 1.0])
    if abs(ref @ up) > 0.999:
        ref = np.array([1.0, 0.0, 0.0])
    e0 = ref - (ref @ up) * up
    e0 /= np.linalg.norm(e0)
    e90 = np.cross(up, e0)
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    direction = math.cos(el) * (math.cos(az) * e0 + math.sin(az) * e90) + math.sin(el) * up
    return np.asarray(target, dtype=float) + distance * direction


def camera_from_description(
    distance: float,
    elevation_deg: float,
    azimuth_deg: float,
    yfov: float,
    width: int,
    height: int,
    target: Float[ArrayLike, "3"] | Sequence[float] = (0.0, 0.0, 0.0),
    *,
    name: str = "camera",
    up: Float[ArrayLike, "3"] | Sequence[float] = (0.0, 1.0, 0.0),
    znear: float | None = None,
    zfar: float | None = None,
) -> Camera:
    """A camera on a sphere around `target`, looking at it.

    Arguments:
        distance: eye-to-target distance (> 0).
        elevation_deg: angle above the plane orthogonal to `up`, in (-90, 90).
        azimuth_deg: angle about `up`; 0 is along +z (or +x if `up` is along
            z), 90 a right-handed quarter turn about `up`.
        yfov: vertical field of view, radians.
        width, height: image size in pixels.
        target: the point looked at.
        name: camera name.
        up: world up direction.
        znear, zfar: clipping planes (default distance/100 and distance*100).

    Returns:
        The `Camera`.
    """
    if not (isinstance(distance, (int, float)) and math.isfinite(distance) and distance > 0):
        raise WitherInputError(f"camera {name!r}: distance must be a positive number, got {distance!r}")
    if not -90.0 < float(elevation_deg) < 90.0:
        raise WitherInputError(f"camera {name!r}: elevation_deg must be in (-90, 90), got {elevation_deg!r}")
    if not math.isfinite(float(azimuth_deg)):
        raise WitherInputError(f"camera {name!r}: azimuth_deg must be finite, got {azimuth_deg!r}")
    eye = _orbit_eye(float(distance), float(elevation_deg), float(azimuth_deg), target, up)
    pose = np.asarray(look_at(eye, target, up))
    znear = distance / 100.0 if znear is None else znear
    zfar = distance * 100.0 if zfar is None else zfar
    return Camera(name, width, height, yfov, pose, znear, zfar)


def orbit_cameras(
    n: int,
    distance: float,
    elevation_deg: float,
    yfov: float,
    width: int,
    height: int,
    target: Float[ArrayLike, "3"] | Sequence[float] = (0.0, 0.0, 0.0),
    *,
    azimuth0_deg: float = 0.0,
    up: Float[ArrayLike, "3"] | Sequence[float] = (0.0, 1.0, 0.0),
    znear: float | None = None,
    zfar: float | None = None,
    prefix: str = "view",
) -> list[Camera]:
    """A turntable: `n` cameras evenly spaced in azimuth around `target`.

    Arguments:
        n: number of views (>= 1).
        distance, elevation_deg, yfov, width, height, target, up, znear, zfar:
            as in `camera_from_description`.
        azimuth0_deg: azimuth of the first view.
        prefix: views are named f"{prefix}_{k:03d}".

    Returns:
        A list of `n` cameras, view k at azimuth azimuth0_deg + 360 k / n.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise WitherInputError(f"orbit_cameras: n must be a positive integer, got {n!r}")
    return [
        camera_from_description(
            distance, elevation_deg, azimuth0_deg + 360.0 * k / n, yfov, width, height, target,
            name=f"{prefix}_{k:03d}", up=up, znear=znear, zfar=zfar,
        )
        for k in range(n)
    ]


# ------------------------------------------------------- pixel conventions
# See the module docstring's table. Points are (..., 2) arrays (x, y).


def _points(points, what: str) -> Array:
    p = jnp.asarray(points, dtype=float)
    if p.ndim < 1 or p.shape[-1] != 2:
        raise WitherInputError(f"{what}: points must have shape (..., 2), got {p.shape}")
    return p


def opencv_to_pixels(points: Float[ArrayLike, "*batch 2"] | Sequence) -> Float[Array, "*batch 2"]:
    """OpenCV image coordinates (pixel centres at integers, y down) to ``pixels``
    (top-left corner at 0, centres at +0.5, y down): ``+ 0.5`` on both axes.

    Arguments:
        points: (..., 2) ``(x, y)`` in the ``opencv`` convention.

    Returns:
        (..., 2) the same points in the ``pixels`` convention.
    """
    return _points(points, "opencv_to_pixels") + 0.5


def pixels_to_opencv(points: Float[ArrayLike, "*batch 2"] | Sequence) -> Float[Array, "*batch 2"]:
    """Inverse of `opencv_to_pixels`: ``- 0.5`` on both axes.

    Arguments:
        points: (..., 2) ``(x, y)`` in the ``pixels`` convention.

    Returns:
        (..., 2) the same points in the ``opencv`` convention.
    """
    return _points(points, "pixels_to_opencv") - 0.5


def opengl_to_pixels(points: Float[ArrayLike, "*batch 2"] | Sequence, height: int) -> Float[Array, "*batch 2"]:
    """OpenGL window coordinates (bottom-left corner at 0, y up, centres at +0.5)
    to ``pixels``: ``(x, height - y)``.

    Arguments:
        points: (..., 2) ``(x, y)`` in the ``opengl`` convention.
        height: the image height in pixels.

    Returns:
        (..., 2) the same points in the ``pixels`` convention.
    """
    p = _points(points, "opengl_to_pixels")
    return jnp.stack([p[..., 0], float(_positive_int(height, "height")) - p[..., 1]], axis=-1)


def pixels_to_opengl(points: Float[ArrayLike, "*batch 2"] | Sequence, height: int) -> Float[Array, "*batch 2"]:
    """Inverse of `opengl_to_pixels` (the same flip): ``(x, height - y)``.

    Arguments:
        points: (..., 2) ``(x, y)`` in the ``pixels`` convention.
        height: the image height in pixels.

    Returns:
        (..., 2) the same points in the ``opengl`` convention.
    """
    p = _points(points, "pixels_to_opengl")
    return jnp.stack([p[..., 0], float(_positive_int(height, "height")) - p[..., 1]], axis=-1)


def _positive_int(v, label: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
        raise WitherInputError(f"{label} must be a positive integer, got {v!r}")
    return int(v)


# OpenCV's camera axes (x right, y down, z forward) against OpenGL's (x right, y up, z back).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0])


def camera_from_opencv(
    K: Float[ArrayLike, "3 3"],
    width: int,
    height: int,
    R: Float[ArrayLike, "3 3"] | None = None,
    t: Float[ArrayLike, "3"] | Sequence[float] | None = None,
    *,
    name: str = "camera",
    znear: float = 0.05,
    zfar: float = 100.0,
    rtol: float = 1e-9,
) -> Camera:
    """The `Camera` of an OpenCV pinhole: ``u = K (R X + t)`` in the ``opencv`` convention.

    OpenCV's ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` has its principal
    point ``(cx, cy)`` in the ``opencv`` convention (pixel centres at integers),
    so the camera's principal point in ``pixels`` is ``(cx + 0.5, cy + 0.5)``;
    ``R, t`` map world points into OpenCV's camera axes (x right, y down, z
    forward; `cv2.solvePnP`'s ``rvec, tvec``). A point that OpenCV projects
    to ``u`` is projected by `project` to ``opencv_to_pixels(u)``. Lens
    distortion is not modelled: undistort first.

    Arguments:
        K: (3, 3) intrinsic matrix; square pixels (``fx == fy`` to ``rtol``) and no skew.
        width, height: image size in pixels.
        R: (3, 3) world-to-camera rotation (default identity).
        t: (3,) world-to-camera translation (default 0).
        name: camera name.
        znear, zfar: clipping planes (world units).
        rtol: relative tolerance of the square-pixel and no-skew checks.

    Returns:
        The `Camera` (``yfov = 2 atan(height / (2 fy))``, ``principal_offset =
        (cx + 0.5 - width / 2, cy + 0.5 - height / 2)``).

    Raises:
        WitherInputError: a K that is not 3x3, not finite, has non-square pixels,
            skew, a non-positive focal length, or an R that is not a rotation.
    """
    K = np.asarray(K, dtype=float)
    width, height = _positive_int(width, "width"), _positive_int(height, "height")
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise WitherInputError(f"camera {name!r}: K must be a finite 3x3 matrix, got shape {K.shape}")
    fx, fy, s, cx, cy = K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2]
    if not (fx > 0 and fy > 0):
        raise WitherInputError(f"camera {name!r}: K's focal lengths must be positive, got fx={fx:g}, fy={fy:g}")
    if abs(fx - fy) > rtol * fy or abs(s) > rtol * fy or np.any(np.abs(K[2] - [0.0, 0.0, 1.0]) > rtol) or abs(K[1, 0]) > rtol * fy:
        raise WitherInputError(f"camera {name!r}: K must have square pixels (fx == fy), no skew and last row [0, 0, 1]; "
                               f"got fx={fx:g}, fy={fy:g}, skew={s:g}")
    R = np.eye(3) if R is None else np.asarray(R, dtype=float)
    t = np.zeros(3) if t is None else np.asarray(t, dtype=float).reshape(-1)
    if R.shape != (3, 3) or t.shape != (3,) or not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise WitherInputError(f"camera {name!r}: R must be a finite 3x3 rotation and t a finite 3-vector")
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0):
        raise WitherInputError(f"camera {name!r}: R is not a rotation (R^T R != I or det R < 0)")
    view = np.eye(4)  # world -> OpenGL camera axes
    view[:3, :3] = _CV_TO_GL @ R
    view[:3, 3] = _CV_TO_GL @ t
    pose = np.eye(4)
    pose[:3, :3] = view[:3, :3].T
    pose[:3, 3] = -view[:3, :3].T @ view[:3, 3]
    yfov = 2.0 * math.atan(0.5 * height / fy)
    offset = (cx + 0.5 - 0.5 * width, cy + 0.5 - 0.5 * height)
    return Camera(name, width, height, yfov, pose, znear, zfar, principal_offset=offset)


def camera_to_opencv(camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OpenCV's ``(K, R, t)`` of a camera: the inverse of `camera_from_opencv`.

    Arguments:
        camera: the `Camera`.

    Returns:
        ``(K (3, 3), R (3, 3), t (3,))``, NumPy: ``K``'s principal point in the
        ``opencv`` convention (``pixels`` minus 0.5), ``R, t`` world to OpenCV's
        camera axes (x right, y down, z forward).
    """
    if not isinstance(camera, Camera):
        raise WitherInputError(f"camera_to_opencv needs a fitting Camera, got {type(camera).__name__}")
    f = float(camera.focal_px())
    cx, cy = (np.asarray(camera.principal_point(), dtype=float) - 0.5).tolist()
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    view = np.linalg.inv(np.asarray(camera.pose, dtype=float))
    R = _CV_TO_GL @ view[:3, :3]
    t = _CV_TO_GL @ view[:3, 3]
    return K, R, t
