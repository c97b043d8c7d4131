"""Pinhole cameras in pyrender's convention, and the projection they rasterise with.

A `Camera` is what `pyrender.PerspectiveCamera(yfov, znear, zfar,
aspectRatio=width / height)` placed at `pose` in a scene and rendered by an
`OffscreenRenderer(width, height)` sees:

- `pose` is camera-to-world (4x4), OpenGL axes: the camera looks down its own
  -z axis, +y is up in the image, +x is right.
- pixel coordinates have (0, 0) at the top-left corner of the image, x to the
  right, y down; the centre of pixel (row i, column j) is (j + 0.5, i + 0.5).
- `depth` is the distance along the viewing axis (-z in camera space), the
  quantity pyrender's depth buffer returns; points with depth <= 0 are behind
  the camera and their pixel coordinates are meaningless.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from wither_jax._errors import WitherInputError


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
    """

    name: str = eqx.field(static=True)
    width: int = eqx.field(static=True)
    height: int = eqx.field(static=True)
    yfov: Float[Array, ""]
    pose: Float[Array, "4 4"]
    znear: Float[Array, ""]
    zfar: Float[Array, ""]

    def __init__(self, name, width, height, yfov, pose, znear=0.05, zfar=100.0):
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
        if self.pose.shape != (4, 4):
            raise WitherInputError(f"camera {name!r}: pose must be 4x4, got shape {self.pose.shape}")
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

    def projection_matrix(self) -> Float[Array, "4 4"]:
        """The OpenGL projection matrix pyrender builds for this camera."""
        t = jnp.tan(0.5 * self.yfov)
        n, f = self.znear, self.zfar
        zero = jnp.zeros_like(t)
        return jnp.array(
            [
                [1.0 / (self.aspect * t), zero, zero, zero],
                [zero, 1.0 / t, zero, zero],
                [zero, zero, (f + n) / (n - f), 2.0 * f * n / (n - f)],
                [zero, zero, -1.0 + zero, zero],
            ]
        )


def world_to_camera(camera: Camera, points: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 3"]:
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
    camera: Camera, points: Float[ArrayLike, "*batch 3"]
) -> tuple[Float[Array, "*batch 2"], Float[Array, "*batch"]]:
    """Project world points to pixel coordinates, as pyrender rasterises them.

    Arguments:
        camera: the camera.
        points: world coordinates, shape (..., 3).

    Returns:
        `(pixels, depth)`: pixels (..., 2) as (x right, y down) with the image's
        top-left corner at (0, 0) and pixel centres at +0.5; depth (...,) the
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
    x = 0.5 * camera.width + f * pc[..., 0] / safe
    y = 0.5 * camera.height - f * pc[..., 1] / safe
    return jnp.stack([x, y], axis=-1), depth


def look_at(
    eye: Float[ArrayLike, "3"],
    target: Float[ArrayLike, "3"] = (0.0, 0.0, 0.0),
    up: Float[ArrayLike, "3"] = (0.0, 1.0, 0.0),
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
    target: Float[ArrayLike, "3"] = (0.0, 0.0, 0.0),
    *,
    name: str = "camera",
    up: Float[ArrayLike, "3"] = (0.0, 1.0, 0.0),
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
    target: Float[ArrayLike, "3"] = (0.0, 0.0, 0.0),
    *,
    azimuth0_deg: float = 0.0,
    up: Float[ArrayLike, "3"] = (0.0, 1.0, 0.0),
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
