"""Per-time rigid poses of the fruit: registration of photos taken on different days.

A person puts the fruit back on the board each day in a slightly different place and turn. A
`Registration` names the observation times whose pose is fitted (as nuisances, beside the
physics) and where each starts; every other time is the reference frame (the rest mesh's, built
from it). A pose is a turn by ``yaw_deg`` about the vertical ``axis`` through ``pivot`` and a
translation ``(x_mm, y_mm, z_mm)`` along ``(e1, e2, axis)``, an orthonormal frame with ``e1``
the component of board x perpendicular to the axis:

    q' = pivot + R_axis(yaw) (q - pivot) + 1e-3 (x e1 + y e2 + z axis)

Degrees and millimetres keep the solver's columns of the same order as the pixels' (the column
scaling does the rest). ``z_mm`` is needed although the fruit stands on the board: a fruit
shrinks towards its centre in the simulation but stays on the board in the photos, so its
centre sinks by what its lower half lost.

`initial_registration` starts each time's translation from the masks: the least-squares point
of the rays through the masks' centroids, against the reference time's; the turn starts at 0
(`fitting.photos.refine_surface` then picks each day's starting turn from a grid by silhouette
overlap, for fruits that are not round).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from wither_jax import WitherInputError

from ._camera import Camera

#: The components of one pose, in the solver's order (and units).
POSE_COMPONENTS = ("yaw_deg", "x_mm", "y_mm", "z_mm")
#: With ``Registration(scale=True)``: the log of the time's linear size about the pivot first.
SCALED_POSE_COMPONENTS = ("log_scale",) + POSE_COMPONENTS


@dataclasses.dataclass(frozen=True)
class Registration:
    """Which observation times get a fitted rigid pose, and where they start.

    Attributes:
        times_s: the observation times (s) whose pose is fitted; every other time is the
            reference frame (identity pose).
        start: per time, ``(yaw_deg, x_mm, y_mm, z_mm)`` to start from (default all 0).
        axis: the vertical axis (world frame; the board's normal, +z in the board frame).
        pivot: the point the turn is about (world frame, metres); default the rest mesh's centroid.
        scale: also fit each time's size, a factor ``exp(log_scale)`` about the pivot applied
            before the pose (`SCALED_POSE_COMPONENTS`): for silhouettes whose overall size is not
            to be trusted from day to day (a segmentation that changes with each day's light),
            so that the size comes from scale readings instead.
    """

    times_s: tuple
    start: tuple = ()
    axis: tuple = (0.0, 0.0, 1.0)
    pivot: tuple | None = None
    scale: bool = False

    def __post_init__(self):
        times = tuple(float(t) for t in self.times_s)
        if not all(math.isfinite(t) and t >= 0 for t in times) or len(set(times)) != len(times):
            raise WitherInputError(f"registration times must be distinct finite times >= 0 s, got {self.times_s!r}")
        k = len(self.components)
        start = tuple(tuple(float(v) for v in s) for s in self.start) if self.start else tuple((0.0,) * k for _ in times)
        if len(start) != len(times) or any(len(s) != k or not all(math.isfinite(v) for v in s) for s in start):
            raise WitherInputError(f"registration start must give ({', '.join(self.components)}) for each of the {len(times)} times")
        axis = np.asarray(self.axis, float)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) == 0:
            raise WitherInputError(f"registration axis must be a non-zero 3-vector, got {self.axis!r}")
        if self.pivot is not None and (np.shape(self.pivot) != (3,) or not np.all(np.isfinite(self.pivot))):
            raise WitherInputError(f"registration pivot must be a finite 3-vector (metres), got {self.pivot!r}")
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "axis", tuple(float(a) for a in axis / np.linalg.norm(axis)))
        if self.pivot is not None:
            object.__setattr__(self, "pivot", tuple(float(p) for p in self.pivot))

    @property
    def components(self) -> tuple:
        """The components fitted per time: `POSE_COMPONENTS`, or `SCALED_POSE_COMPONENTS` with ``scale``."""
        return SCALED_POSE_COMPONENTS if self.scale else POSE_COMPONENTS

    def with_scale(self) -> Registration:
        """The same poses with each time's size fitted too (starting at 1)."""
        if self.scale:
            return self
        return Registration(self.times_s, tuple((0.0, *s) for s in self.start), axis=self.axis, pivot=self.pivot, scale=True)

    def labels(self) -> list[str]:
        """``pose[t=DAYS d].COMPONENT`` for every fitted component, in the solver's order."""
        return [f"pose[t={t / 86400:g} d].{c}" for t in self.times_s for c in self.components]

    def frame(self, rest_nodes: np.ndarray) -> np.ndarray:
        """(4, 3) rows ``pivot, e1, e2, axis`` (see the module docstring)."""
        pivot = np.asarray(rest_nodes, float).mean(axis=0) if self.pivot is None else np.asarray(self.pivot)
        return np.concatenate([pivot[None], axis_frame(self.axis)])


def axis_frame(axis) -> np.ndarray:
    """(3, 3) rows ``e1, e2, axis``: an orthonormal frame whose ``e1`` is board x made perpendicular to the (unit) ``axis``."""
    up = np.asarray(axis, float) / np.linalg.norm(axis)
    e1 = np.array([1.0, 0.0, 0.0]) - up[0] * up
    if np.linalg.norm(e1) < 1e-6:
        e1 = np.array([0.0, 1.0, 0.0]) - up[1] * up
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1), up])


def apply_pose(points: Float[Array, "V 3"], pose: Float[Array, " k"], frame: Float[ArrayLike, "4 3"]) -> Float[Array, "V 3"]:
    """``points`` moved by ``pose = (yaw_deg, x_mm, y_mm, z_mm)`` in ``frame`` (`Registration.frame`);
    a 5-vector ``(log_scale, yaw_deg, ...)`` first scales them by ``exp(log_scale)`` about the pivot."""
    frame = jnp.asarray(frame, points.dtype)
    pivot, e1, e2, up = frame[0], frame[1], frame[2], frame[3]
    if pose.shape[0] == len(SCALED_POSE_COMPONENTS):
        points = pivot + jnp.exp(pose[0]) * (points - pivot)
        pose = pose[1:]
    elif pose.shape[0] != len(POSE_COMPONENTS):
        raise WitherInputError(f"a pose has {len(POSE_COMPONENTS)} or {len(SCALED_POSE_COMPONENTS)} components, got {pose.shape[0]}")
    d = points - pivot
    a, b = d @ e1, d @ e2
    th = jnp.deg2rad(pose[0])
    c, s = jnp.cos(th), jnp.sin(th)
    shift = 1e-3 * (pose[1] * e1 + pose[2] * e2 + pose[3] * up)
    return points + ((c - 1.0) * a - s * b)[:, None] * e1 + (s * a + (c - 1.0) * b)[:, None] * e2 + shift


def _ray(camera: Camera, pixel) -> tuple[np.ndarray, np.ndarray]:
    """Origin and unit direction (world) of the ray through ``pixel`` (``pixels`` convention)."""
    pose = np.asarray(camera.pose, float)
    f = float(camera.focal_px())
    cx, cy = np.asarray(camera.principal_point(), float)
    d_cam = np.array([(pixel[0] - cx) / f, -(pixel[1] - cy) / f, -1.0])  # OpenGL axes: y up, looks down -z
    d = pose[:3, :3] @ d_cam
    return pose[:3, 3], d / np.linalg.norm(d)


def triangulate_centroid(cameras, masks) -> np.ndarray:
    """The least-squares point of the rays through the masks' centroids (world, metres).

    Arguments:
        cameras: one `Camera` per mask.
        masks: (H, W) bool masks.

    Returns:
        (3,) the point closest (in the sum of squared distances) to every ray.
    """
    A, rhs = np.zeros((3, 3)), np.zeros(3)
    for cam, m in zip(cameras, masks):
        v, u = np.nonzero(np.asarray(m))
        if len(u) == 0:
            raise WitherInputError(f"camera {cam.name!r}: the mask is empty")
        o, d = _ray(cam, (u.mean() + 0.5, v.mean() + 0.5))
        P = np.eye(3) - np.outer(d, d)
        A += P
        rhs += P @ o
    if np.linalg.cond(A) > 1e8:
        raise WitherInputError("the masks' rays are parallel: triangulating the fruit needs views from different directions")
    return np.linalg.solve(A, rhs)


def initial_registration(cameras: dict, observations, reference_time_s: float | None = None, *, axis=(0.0, 0.0, 1.0),
                         pivot=None) -> Registration:
    """A `Registration` of every observation time but the reference, started from the masks.

    Each time's translation starts at its triangulated mask centroid (`triangulate_centroid`)
    minus the reference time's, in the pose frame; the turn at 0.

    Arguments:
        cameras: `Camera`s by name.
        observations: the `fitting.Observation`s (at least two views at every time).
        reference_time_s: the time of the rest frame (default the earliest).
        axis, pivot: as in `Registration`.

    Returns:
        The `Registration`.
    """
    by_time: dict = {}
    for o in observations:
        by_time.setdefault(float(o.time_s), []).append(o)
    ref = min(by_time) if reference_time_s is None else float(reference_time_s)
    if ref not in by_time:
        raise WitherInputError(f"no observation at the reference time {ref:g} s")
    for t, obs in by_time.items():
        if len(obs) < 2:
            raise WitherInputError(f"only one view at t = {t / 86400:g} d: registering a day needs at least two")
    centre = {t: triangulate_centroid([cameras[o.camera] for o in obs], [o.mask for o in obs]) for t, obs in by_time.items()}
    frame = axis_frame(axis)
    times = sorted(t for t in by_time if t != ref)
    start = [(0.0, *(1e3 * frame @ (centre[t] - centre[ref]))) for t in times]
    return Registration(tuple(times), tuple(start), axis=axis, pivot=pivot)
