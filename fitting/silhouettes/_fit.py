"""Fitting simulation parameters to silhouettes over time (masks from several cameras).

One `wither_jax.rollout` with ``save_fields=True`` reaches the last observation
time; the skin at each observation time is the linear interpolation between
the two recorded rows around it (static weights: the times need not be
multiples of ``dt``). Each (camera, time) pair is soft-rasterised
(`fitting.silhouettes.soft_silhouette`) and compared with its mask.

Residuals (least squares, ``0.5 |r|^2`` is minimised):

* per pixel, ``(S(p) - M(p)) / sqrt(area_i)`` with ``S`` the soft silhouette,
  ``M`` the mask and ``area_i`` the mask's pixel count, so every observation
  weighs the same whatever its size. At a perfect match of a hard mask this is
  a smooth surrogate of ``1 - IoU`` (which is reported per observation);
* optionally (``contour_weight > 0``) ``sqrt(contour_weight) * S(p) * dist(p)``
  with ``dist`` the distance to the mask (`boundary_distance_map`): a pull
  towards a target that the prediction does not overlap;
* for ``loss_field``, the patch smoothness residuals of
  `fitting.parameters.smoothness_residuals`.

Image offsets (a nuisance, on by default: ``image_offset=True``): every camera
that has observations gets a sub-pixel principal-point correction ``(dx, dy)``
(pixels, x right, y down), added to its `Camera.principal_offset` before it
rasterises, i.e. the whole projected mesh moves by ``(dx, dy)`` in that
camera's images. A renderer whose mask is not centred on its pixels' centres
(pyrender's depth buffer samples each pixel at (0.375, 0.875) from its
top-left corner: its masks sit (+0.125, -0.375) px off) or a principal point
calibrated to a pixel would otherwise bias the physics. The offsets start at 0
and have no prior: a camera's outline at any one time fixes its 2D position
to a small fraction of a pixel, which a physical parameter cannot mimic (it
changes the outline's size and shape, not where the whole outline sits). The
solver's vector is ``[physics (space.physics.size), dx_0, dy_0, dx_1, ...]``
(`FitSpace`); the physics' intervals come from the full covariance, i.e. with
the offsets' uncertainty marginalised.

Solvers (`fitting.solvers.solve`): Levenberg-Marquardt / Gauss-Newton with a
forward-mode Jacobian (the rasteriser's plain-JAX path, ``autodiff="forward"``)
for a few scalars; BFGS on ``0.5 |r|^2`` with reverse mode (the rasteriser's
hand-written VJP) for the loss-multiplier field. Positive parameters are
fitted in log space (`fitting.ParameterSpace`). ``throw=False``; the result
code is reported as optimistix gives it.

Poses (``registration``, a `fitting.Registration`): the fruit at each listed
time is the simulated one turned about the vertical and moved (`fitting.silhouettes._registration`),
4 nuisances a time, for photos of a fruit put back on the board each day.

Forward-mode Jacobian with nuisances: an observation depends on its camera's
offset and its time's pose alone (its *local* nuisances), and the rollout on
none, so instead of ``p + n_nuisance`` tangents through everything
(``jax.jacfwd``), the residuals carry a custom JVP: ``p`` tangents through the
rollout, ``p + n_local`` through each observation's rasterisation (the same
matrix, checked against ``jacfwd`` and finite differences in
``tests/test_image_offset.py`` and ``tests/test_registration.py``). The
observations of cameras of one image size are rasterised in one `jax.lax.map`
(compiled once per size, the cameras among its inputs).

Uncertainty (scalar fits): Gauss-Newton ``(J^T J)^-1 sigma^2`` with
``sigma^2 = |r|^2 / (n_eff - p)`` (``p`` counting the image offsets) and ``n_eff`` the number of *informative*
pixels (soft prediction or mask within the boundary band), not all pixels:
pixels far inside or outside carry no information and would shrink the
interval. Neighbouring boundary pixels are correlated, so the interval is an
approximation; treat it as indicative. No interval is given for the
regularised loss field (the prior dominates the poorly seen patches).
"""

from __future__ import annotations

import dataclasses
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import wither_jax as wj
from jaxtyping import Array, Float
from wither_jax import WitherInputError

from ._camera import Camera
from ._manifest import check_mask
from ..curves._objective import projected_scale
from ..parameters._parameters import ParameterSpace
from ..parameters._patches import SkinPatches, make_patches, smoothness_residuals
from ._raster import edge_adjacency, pair_capacity, soft_silhouette, tile_pairs
from ._registration import POSE_COMPONENTS, Registration, apply_pose
from ..curves._report import FitReport, agg_subplots, parameter_intervals, solver_stats
from ..solvers._uncertainty import Z95, cluster_meat, covariance, gauss_newton_uncertainty, standard_errors
from ._loss import boundary_distance_map, mask_outline, soft_target


class SilhouetteData(eqx.Module):
    """Observed masks as arrays (one entry per observation; sizes may differ per camera), and
    optionally scale readings fitted with them.

    Attributes:
        masks: per observation, (H, W) target in [0, 1] (the mask, or its `soft_target`;
            above 1/2 exactly on the mask either way).
        dist: per observation, (H, W) distance to the mask / image diagonal.
        weights: (n_obs,) ``1 / sqrt(mask area)``.
        times_s: (n_obs,) observation times.
        mass_times_s: (k,) times of the scale readings, or None (no mass rows).
        mass_kg: (k,) the readings, kg.
        mass_weights: (k,) each reading's row weight (its noise relative to the silhouettes').
    """

    masks: tuple
    dist: tuple
    weights: Float[Array, " n"]
    times_s: Float[Array, " n"]
    mass_times_s: Float[Array, " k"] | None = None
    mass_kg: Float[Array, " k"] | None = None
    mass_weights: Float[Array, " k"] | None = None

    @property
    def n_mass(self) -> int:
        return 0 if self.mass_times_s is None else int(self.mass_times_s.shape[0])


class FitSpace(eqx.Module):
    """The solver's vector of a silhouette fit: the physics, then the image offsets, then the poses.

    Behaves like a `ParameterSpace` for `fitting.solvers.solve` (``size``, ``start``,
    ``start_box``, ``names``, ``apply``, ...) over the whole vector; the
    physics' own space is ``physics``.

    Attributes:
        physics: the `ParameterSpace` of the physical parameters (first ``physics.size`` components).
        offset_cameras: names of the offsets, in order: components ``physics.size + 2 k`` (dx)
            and ``+ 1`` (dy) are offset ``k``'s, in pixels (a camera's name, or ``"shared"``
            for one offset of every camera).
        registration: the `fitting.Registration` whose poses follow the offsets
            (its ``components`` per time), or None.
    """

    physics: ParameterSpace
    offset_cameras: tuple = eqx.field(static=True, default=())
    registration: Registration | None = eqx.field(static=True, default=None)

    @property
    def names(self) -> tuple:
        """The physical parameter names (the offsets and poses are nuisances, not named parameters)."""
        return self.physics.names

    @property
    def patches(self):
        return self.physics.patches

    @property
    def n_physics(self) -> int:
        return self.physics.size

    @property
    def n_offset(self) -> int:
        """Number of offset components (2 per entry of ``offset_cameras``)."""
        return 2 * len(self.offset_cameras)

    @property
    def n_pose(self) -> int:
        """Number of pose components (4 per registered time)."""
        return 0 if self.registration is None else len(self.registration.components) * len(self.registration.times_s)

    @property
    def n_nuisance(self) -> int:
        return self.n_offset + self.n_pose

    @property
    def size(self) -> int:
        """Length of the solver's vector."""
        return self.physics.size + self.n_nuisance

    def nuisance_start(self) -> np.ndarray:
        """(n_nuisance,) the offsets' start (0 px), then the poses' (the registration's start)."""
        poses = [] if self.registration is None else [v for s in self.registration.start for v in s]
        return np.concatenate([np.zeros(self.n_offset), np.asarray(poses, float)])

    @property
    def start(self):
        """(size,) the physics' start (CLI units), then `nuisance_start`."""
        return jnp.concatenate([self.physics.start, jnp.asarray(self.nuisance_start(), self.physics.start.dtype)])

    def slices(self) -> dict:
        """The physics' components by name (as `ParameterSpace.slices`)."""
        return self.physics.slices()

    def offset_labels(self) -> list[str]:
        """``image_offset[CAMERA].x``, ``.y`` per offset component."""
        return [f"image_offset[{c}].{a}" for c in self.offset_cameras for a in "xy"]

    def labels(self) -> list[str]:
        """One label per component: the physics' labels, then `offset_labels`, then the poses'."""
        return self.physics.labels() + self.offset_labels() + ([] if self.registration is None else self.registration.labels())

    def apply(self, params, x):
        """``params`` with the physics set from ``x``'s first components (`ParameterSpace.apply`)."""
        return self.physics.apply(params, x[: self.physics.size])

    def start_box(self, decades: float = 1.0):
        """The physics' multi-start box; every start has the nuisances at their start."""
        lo, hi = self.physics.start_box(decades)
        z = self.nuisance_start()
        return np.concatenate([lo, z]), np.concatenate([hi, z])


class SilhouetteObjective(eqx.Module):
    """Residuals of a silhouette fit as a function of the solver's vector ``x``.

    Build with `SilhouetteObjective.create`. Also offers ``predict``,
    ``scale`` and ``fitted_rows`` (the volume at the observation times) so
    that `fitting.solvers.solve` / `fitting.solvers.evaluate` can scale its columns. ``space``
    is a `FitSpace`: the physics, then the image offsets and poses (if any).

    Each observation rasterises with its own *local* nuisances: its camera's image offset (2
    components, when offsets are fitted) and its time's pose (4, when a registration is fitted;
    0 for the reference time). `local_index` says where in ``x`` they are.
    """

    space: FitSpace
    params: wj.Params
    model: wj.Model = eqx.field(static=True)
    state0: wj.State
    cameras: tuple
    faces: Array
    adjacency: Array  # edge_adjacency(faces), for the contour aggregation under jit
    n_steps: int = eqx.field(static=True)
    rows: tuple = eqx.field(static=True)  # per observation: (row_lo, row_hi, weight_hi)
    cam_index: tuple = eqx.field(static=True)
    max_pairs: tuple = eqx.field(static=True)  # per camera
    sigma: float = eqx.field(static=True)
    contour_weight: float = eqx.field(static=True)
    smoothness: float = eqx.field(static=True)
    cull_backfaces: bool = eqx.field(static=True)
    autodiff: str = eqx.field(static=True)
    aggregate: str = eqx.field(static=True, default="contour")
    offset_slots: tuple = eqx.field(static=True, default=())  # per camera: its offset's index in space.offset_cameras, or -1
    pose_slots: tuple = eqx.field(static=True, default=())  # per observation: its time's index in the registration, or -1
    pose_frame: Array | None = None  # (4, 3) Registration.frame
    fit_mass_scale: bool = eqx.field(static=True, default=True)

    @property
    def n_extra(self) -> int:
        if self.smoothness > 0 and self.space.patches is not None and "loss_field" in self.space.names:
            return int(self.space.patches.adjacency.shape[0])
        return 0

    @property
    def n_nuisance(self) -> int:
        """Number of nuisance components of ``x`` (the image offsets and poses)."""
        return self.space.n_nuisance

    @property
    def n_local(self) -> int:
        """Length of every observation's local nuisance vector (`local_index`)."""
        return (2 if self.space.n_offset else 0) + (len(self.space.registration.components) if self.space.n_pose else 0)

    def local_index(self, i: int) -> np.ndarray:
        """(n_local,) where observation ``i``'s local nuisances are in ``x`` (-1: held at 0)."""
        p, idx = self.space.n_physics, []
        if self.space.n_offset:
            k = self.offset_slots[self.cam_index[i]]
            idx += [p + 2 * k, p + 2 * k + 1] if k >= 0 else [-1, -1]
        if self.space.n_pose:
            k, n = self.pose_slots[i], len(self.space.registration.components)
            j0 = p + self.space.n_offset + n * k
            idx += list(range(j0, j0 + n)) if k >= 0 else [-1] * n
        return np.asarray(idx, np.int64)

    def local_values(self, v, i: int):
        """Observation ``i``'s local nuisances taken from ``v`` (``x``, or a tangent of it)."""
        idx = self.local_index(i)
        return jnp.where(jnp.asarray(idx >= 0), v[np.maximum(idx, 0)], jnp.zeros((), v.dtype))

    def _curve(self, x):
        params = self.space.apply(self.params, x)
        _, curve = wj.rollout(self.model, params, self.state0, self.n_steps, 1, save_fields=True)
        return curve

    def positions_at(self, curve, i: int):
        lo, hi, w = self.rows[i]
        return curve.positions[lo] if w == 0.0 else (1.0 - w) * curve.positions[lo] + w * curve.positions[hi]

    def _soft(self, positions, camera: Camera, local, autodiff: str, max_pairs: int):
        """The soft silhouette of ``positions`` in ``camera``, moved by the ``local`` nuisances."""
        if self.space.n_offset:
            camera = eqx.tree_at(lambda k: k.principal_offset, camera, camera.principal_offset + local[:2].astype(camera.principal_offset.dtype))
        if self.space.n_pose:
            positions = apply_pose(positions, local[-len(self.space.registration.components):].astype(positions.dtype), self.pose_frame)
        return soft_silhouette(positions, self.faces, camera, sigma=self.sigma, max_pairs=max_pairs,
                               cull_backfaces=self.cull_backfaces, autodiff=autodiff, aggregate=self.aggregate,
                               adjacency=self.adjacency)

    def map_by_image_size(self, make_fn, per_obs):
        """``make_fn(max_pairs)(per_obs[i], camera_i)`` for every observation ``i``, traced once per
        image size: a `jax.lax.map` over the observations whose cameras have that size, the
        cameras among its inputs (so 48 photos of one phone compile one rasterisation, not 48;
        a loop, not a vmap, so the rasteriser's overflow `cond` stays a branch). ``max_pairs``
        is the largest of those cameras' pair capacities. Returns the results in order."""
        out = [None] * len(self.cam_index)
        groups: dict = {}
        for i, c in enumerate(self.cam_index):
            groups.setdefault((self.cameras[c].width, self.cameras[c].height), []).append(i)
        for (w, h), idx in groups.items():
            fn = make_fn(max(self.max_pairs[self.cam_index[i]] for i in idx))
            cams = [self._plain_camera(self.cam_index[i]) for i in idx]
            if len(idx) == 1:
                out[idx[0]] = fn(per_obs[idx[0]], cams[0])
                continue
            stacked = jax.tree.map(lambda *a: jnp.stack(a), *[(per_obs[i], cam) for i, cam in zip(idx, cams)])
            res = jax.lax.map(lambda a: fn(*a), stacked)
            for j, i in enumerate(idx):
                out[i] = jax.tree.map(lambda a, j=j: a[j], res)
        return out

    def _plain_camera(self, c: int) -> Camera:
        """Camera ``c`` under a common name, so that cameras of one size stack as one pytree."""
        cam = self.cameras[c]
        return Camera("observation", cam.width, cam.height, cam.yfov, cam.pose, cam.znear, cam.zfar, cam.principal_offset)

    def _per_obs(self, curve, x):
        return [(self.positions_at(curve, i), self.local_values(x, i)) for i in range(len(self.cam_index))]

    def silhouettes(self, x) -> list:
        """Soft silhouettes at ``x``, one per observation (each moved by its local nuisances in ``x``)."""
        return self._silhouettes_of(self._curve(x), x)

    def _silhouettes_of(self, curve, x) -> list:
        make = lambda mp: (lambda a, cam: self._soft(a[0], cam, a[1], self.autodiff, mp))  # noqa: E731
        return self.map_by_image_size(make, self._per_obs(curve, x))

    def _rows(self, i: int, s, data: SilhouetteData):
        """Observation ``i``'s data rows and (contour_weight > 0) contour rows of silhouette ``s``."""
        data_rows = data.weights[i] * (s - data.masks[i]).reshape(-1)
        contour_rows = math.sqrt(self.contour_weight) * (s * data.dist[i]).reshape(-1) if self.contour_weight > 0 else None
        return data_rows, contour_rows

    def mass_predicted(self, curve, data: SilhouetteData):
        """The simulated mass (kg, the mesh's) at the scale readings' times; (0,) without readings."""
        if not data.n_mass:
            return jnp.zeros((0,), curve.observables.mass_kg.dtype)
        return jnp.interp(data.mass_times_s, curve.observables.time_s, curve.observables.mass_kg)

    def mass_scale(self, pred, data: SilhouetteData):
        """The mesh-to-fruit mass ratio ``a`` (variable projection, as `CurveObjective.scale`; 1 if not fitted)."""
        if not self.fit_mass_scale:
            return jnp.ones((), pred.dtype)
        return projected_scale(pred, data.mass_kg, data.mass_weights)

    def mass_rows(self, pred, data: SilhouetteData):
        """``w_i (a m_i - y_i)`` of the scale readings, or None without readings."""
        if not data.n_mass:
            return None
        return data.mass_weights * (self.mass_scale(pred, data) * pred - data.mass_kg)

    def _assemble(self, per_obs, prior, mass=None):
        parts = [d for d, _ in per_obs] + [c for _, c in per_obs if c is not None]
        return jnp.concatenate(parts + ([mass] if mass is not None else []) + ([prior] if prior is not None else []))

    def _prior(self, x):
        if not self.n_extra:
            return None
        return smoothness_residuals(self.space.patches, x[self.space.slices()["loss_field"]], self.smoothness)

    def plain_residuals(self, x: Float[Array, " p"], data: SilhouetteData) -> Float[Array, " m"]:
        """`residuals` without the structured forward-mode rule (plain JAX through everything)."""
        return self.residuals_and_silhouettes(x, data)[0]

    def residuals_and_silhouettes(self, x: Float[Array, " p"], data: SilhouetteData) -> tuple[Float[Array, " m"], list]:
        """`plain_residuals` and the soft silhouettes they came from (one rollout)."""
        curve = self._curve(x)
        sil = self._silhouettes_of(curve, x)
        r = self._assemble([self._rows(i, s, data) for i, s in enumerate(sil)], self._prior(x),
                           self.mass_rows(self.mass_predicted(curve, data), data))
        return r, sil

    def residuals(self, x: Float[Array, " p"], data: SilhouetteData) -> Float[Array, " m"]:
        """Per-pixel residuals of every observation (then contour, scale-reading and regulariser rows).

        Arguments:
            x: (space.size,) the solver's vector: physics, then image offsets (px), then poses.
            data: the `SilhouetteData`.

        Returns:
            (m,) residuals. With ``autodiff="forward"`` and nuisances, its JVP is the
            structured one of the module docstring (the same values as plain JAX).
        """
        if self.autodiff == "forward" and self.n_local:
            return _structured_residuals(x, objective=self, data=data)
        return self.plain_residuals(x, data)

    def nuisance_jacobian(self, x, data: SilhouetteData) -> Float[Array, "m k"]:
        """(m, space.n_nuisance) derivative of the residuals w.r.t. the offsets and poses (dense; for reports)."""
        curve = self._curve(x)
        make = lambda mp: (lambda a, cam: jax.jacfwd(lambda loc: self._soft(a[0], cam, loc, "forward", mp))(a[1]))  # noqa: E731
        jacs = self.map_by_image_size(make, self._per_obs(curve, x))
        n, p = self.space.n_nuisance, self.space.n_physics
        per_obs = []
        for i in range(len(self.cam_index)):
            idx = self.local_index(i)
            js = jacs[i].reshape(-1, self.n_local)  # (pixels, n_local)
            keep = np.flatnonzero(idx >= 0)
            full = jnp.zeros((js.shape[0], n), js.dtype).at[:, idx[keep] - p].set(js[:, keep])
            d = data.weights[i] * full
            cr = math.sqrt(self.contour_weight) * data.dist[i].reshape(-1, 1) * full if self.contour_weight > 0 else None
            per_obs.append((d, cr))
        mass = None if not data.n_mass else jnp.zeros((data.n_mass, n), x.dtype)
        prior = None if not self.n_extra else jnp.zeros((self.n_extra, n), x.dtype)
        return self._assemble(per_obs, prior, mass)

    def row_clusters(self, data: SilhouetteData, tile: int) -> np.ndarray:
        """Cluster id of every residual row: its camera and ``tile`` x ``tile`` pixel
        tile, pooled over times (the same stretch of outline seen again); every scale
        reading its own; the prior's rows get -1. For `fitting.solvers._uncertainty.cluster_meat`."""
        n_tiles = [-(-cam.height // tile) * -(-cam.width // tile) for cam in self.cameras]
        first = np.concatenate([[0], np.cumsum(n_tiles)])  # each camera's own range of ids
        per_obs = []
        for c in self.cam_index:
            h, w = self.cameras[c].height, self.cameras[c].width
            ty, tx = np.arange(h)[:, None] // tile, np.arange(w)[None, :] // tile
            per_obs.append((first[c] + ty * -(-w // tile) + tx).reshape(-1))
        parts = per_obs * (2 if self.contour_weight > 0 else 1)
        mass = [first[-1] + np.arange(data.n_mass)]
        return np.concatenate(parts + mass + [np.full(self.n_extra, -1)])

    # --- what `fitting.solvers.evaluate` expects (a volume curve beside the residuals and Jacobian)
    def predict(self, x, times_s):
        curve = self._curve(x)
        return jnp.interp(times_s, curve.observables.time_s, curve.observables.volume_m3)

    def scale(self, pred, data):
        return jnp.ones((), pred.dtype)

    def fitted_rows(self, x, data):
        curve = self._curve(x)
        return curve.observables.time_s, curve.observables.volume_m3

    @classmethod
    def create(cls, model, params, space, cameras: dict, observations, *, sigma=1.0, contour_weight=0.0,
               smoothness=1.0, cull_backfaces=True, autodiff="forward", pair_margin=1.2, aggregate="contour",
               image_offset: bool | str = True, registration: Registration | None = None, fit_mass_scale: bool = True):
        """The objective of fitting ``space`` to ``observations`` seen by ``cameras``.

        Arguments:
            model, params: the `wither_jax.Model` and its run's `wither_jax.Params`.
            space: the physics' `ParameterSpace` (or a `FitSpace`, whose physics is taken).
            cameras: `Camera`s by name.
            observations: the `fitting.Observation`s.
            sigma, contour_weight, smoothness, cull_backfaces, autodiff, aggregate: as in `fit_silhouettes`.
            pair_margin: the rasteriser's pair list is this times the rest mesh's pairs (a
                drying fruit's outline needs fewer; more than the list holds takes the
                rasteriser's exact, slow path). Padding costs its share of the pair work
                (benchmarks/RESULTS.md, soft rasteriser).
            image_offset: True (or ``"camera"``): a 2D image offset per observed camera;
                ``"shared"``: one for all cameras (one lens); False: none (module docstring).
            registration: the `fitting.Registration` of times whose rigid pose is fitted, or None.
            fit_mass_scale: eliminate the mesh-to-fruit mass ratio of scale readings (else 1).

        Returns:
            The `SilhouetteObjective`.
        """
        physics = space.physics if isinstance(space, FitSpace) else space
        if image_offset not in (True, False, "camera", "shared"):
            raise WitherInputError(f"image_offset must be True, False, 'camera' or 'shared', got {image_offset!r}")
        dt = float(params.dt)
        t_max = max(o.time_s for o in observations)
        n_steps = wj.steps_to_reach(t_max, dt, "the last observation's time")
        rows = []
        for o in observations:
            f = o.time_s / dt
            lo = min(int(math.floor(f + 1e-9)), n_steps)
            w = f - lo
            w = 0.0 if abs(w) < 1e-9 else float(w)
            rows.append((lo, min(lo + 1, n_steps), w))
        names = list(cameras)
        cam_index = tuple(names.index(o.camera) for o in observations)
        if image_offset == "shared":
            seen, slots = ["shared"], tuple(0 for _ in names)
        else:
            seen = [n for n in names if names.index(n) in cam_index] if image_offset else []
            slots = tuple(seen.index(n) if n in seen else -1 for n in names)
        pose_slots, frame = (), None
        if registration is not None:
            times = registration.times_s
            match = lambda t: next((k for k, rt in enumerate(times) if abs(rt - t) <= 1e-6 * max(1.0, abs(t))), -1)  # noqa: E731
            pose_slots = tuple(match(o.time_s) for o in observations)
            unseen = [t for k, t in enumerate(times) if k not in pose_slots]
            if unseen:
                raise WitherInputError(f"registration time {unseen[0]:g} s has no observation")
            frame = jnp.asarray(registration.frame(model.rest_nodes), params.dt.dtype)
        space = FitSpace(physics=physics, offset_cameras=tuple(seen), registration=registration)
        faces = jnp.asarray(model.boundary_faces, jnp.int32)
        rest = jnp.asarray(model.rest_nodes, params.dt.dtype)
        max_pairs = []
        for n in names:
            max_pairs.append(pair_capacity(tile_pairs(rest, faces, cameras[n], sigma=sigma, cull_backfaces=cull_backfaces), pair_margin))
        return cls(space=space, params=params, model=model, state0=wj.init_state(model, params), cameras=tuple(cameras[n] for n in names),
                   faces=faces, adjacency=jnp.asarray(edge_adjacency(model.boundary_faces)), n_steps=n_steps, rows=tuple(rows), cam_index=cam_index, max_pairs=tuple(max_pairs),
                   sigma=float(sigma), contour_weight=float(contour_weight),
                   smoothness=float(smoothness) if "loss_field" in space.names else 0.0,
                   cull_backfaces=bool(cull_backfaces), autodiff=autodiff, aggregate=aggregate, offset_slots=slots,
                   pose_slots=pose_slots, pose_frame=frame, fit_mass_scale=bool(fit_mass_scale))


@eqx.filter_custom_jvp
def _structured_residuals(x, *, objective, data):
    return objective.plain_residuals(x, data)


@_structured_residuals.def_jvp
def _structured_residuals_jvp(primals, tangents, *, objective, data):
    # Every tangent is taken from the primal alone (the p physics tangents of the
    # rollout; per observation, those p and its n_local nuisance tangents through
    # its own rasterisation), so under jacfwd / vmap this runs once and only the
    # final contraction with ``tx`` is batched. The rasteriser is traced once per
    # camera, as in plain jacfwd.
    (x,), (tx,) = primals, tangents
    p, nl = objective.space.n_physics, objective.n_local
    eye = jnp.eye(p, dtype=x.dtype)
    x_rest = x[p:]

    def rollout_outputs(z):
        curve = objective._curve(jnp.concatenate([z, x_rest]))
        return curve.positions, objective.mass_predicted(curve, data)

    (pos, mpred), (dpos, dmpred) = jax.vmap(lambda t: jax.jvp(rollout_outputs, (x[:p],), (t,)), out_axes=((None, None), 0))(eye)
    t_loc = jnp.concatenate([jnp.zeros((p, nl), x.dtype), jnp.eye(nl, dtype=x.dtype)])

    def make(max_pairs):
        def one(args, cam):
            sil = lambda q, loc: objective._soft(q, cam, loc, "forward", max_pairs)  # noqa: E731
            q, dq, loc = args
            t_pos = jnp.concatenate([dq, jnp.zeros((nl,) + q.shape, q.dtype)])
            return jax.vmap(lambda a, b: jax.jvp(sil, (q, loc), (a, b)), out_axes=(None, 0))(t_pos, t_loc.astype(loc.dtype))

        return one

    def at(i):
        lo, hi, w = objective.rows[i]
        loc = objective.local_values(x, i)
        if w == 0.0:
            return pos[lo], dpos[:, lo], loc
        return (1.0 - w) * pos[lo] + w * pos[hi], (1.0 - w) * dpos[:, lo] + w * dpos[:, hi], loc

    sils = objective.map_by_image_size(make, [at(i) for i in range(len(objective.cam_index))])
    per_obs = []
    for i in range(len(objective.cam_index)):
        s, ds = sils[i]
        ds = ds.reshape(p + nl, -1)
        ts = ds.T @ jnp.concatenate([tx[:p], objective.local_values(tx, i)])  # d S / d x . tx
        d, cr = objective._rows(i, s, data)
        td = data.weights[i] * ts
        tc = None if cr is None else math.sqrt(objective.contour_weight) * data.dist[i].reshape(-1) * ts
        per_obs.append(((d, td), None if cr is None else (cr, tc)))
    mass = None
    if data.n_mass:
        mass = jax.jvp(lambda m: objective.mass_rows(m, data), (mpred,), (dmpred.T @ tx[:p],))
    prior = None if not objective.n_extra else jax.jvp(objective._prior, (x,), (tx,))
    pick = lambda pair, k: None if pair is None else pair[k]  # noqa: E731
    r = objective._assemble([(d[0], pick(cr, 0)) for d, cr in per_obs], pick(prior, 0), pick(mass, 0))
    t = objective._assemble([(d[1], pick(cr, 1)) for d, cr in per_obs], pick(prior, 1), pick(mass, 1))
    return r, t


def silhouette_data(cameras: dict, observations, dtype, *, sigma: float | None = None) -> SilhouetteData:
    """The `SilhouetteData` of observations (checks each mask's size against its camera).

    Arguments:
        cameras: `Camera`s by name.
        observations: the `Observation`s.
        dtype: floating dtype of the arrays.
        sigma: if given, the targets are the masks drawn with the contour
            rasteriser's profile at this sigma (`soft_target`); else the binary masks.

    Returns:
        The `SilhouetteData`.
    """
    masks, dist, w = [], [], []
    for i, o in enumerate(observations):
        cam = cameras[o.camera]
        m = np.asarray(o.mask).astype(bool)
        if m.shape != (cam.height, cam.width):
            raise WitherInputError(f"observation {i} (camera {o.camera!r}, t = {o.time_s:g} s): mask is "
                                   f"{m.shape[1]}x{m.shape[0]} but the camera is {cam.width}x{cam.height}")
        check_mask(m, f"observation {i} (camera {o.camera!r}, t = {o.time_s:g} s)")
        masks.append(jnp.asarray(m if sigma is None else soft_target(m, sigma), dtype))
        dist.append(jnp.asarray(boundary_distance_map(m), dtype))
        w.append(1.0 / math.sqrt(m.sum()))
    return SilhouetteData(masks=tuple(masks), dist=tuple(dist), weights=jnp.asarray(w, dtype),
                          times_s=jnp.asarray([o.time_s for o in observations], dtype))


@eqx.filter_jit
def _soft_all(objective, x):
    return objective.silhouettes(x)


@eqx.filter_jit
def _residuals_and_silhouettes(objective, x, data):
    return objective.residuals_and_silhouettes(x, data)


@eqx.filter_jit
def _jac(objective, x, data):
    # The residuals as the aux of their own Jacobian: one rollout, not two.
    def f(z):
        r = objective.residuals(z, data)
        return r, r

    jac, r = jax.jacfwd(f, has_aux=True)(x)
    return r, jac


@eqx.filter_jit
def _jvp_column(objective, x, data, tangent):
    return jax.jvp(lambda z: objective.plain_residuals(z, data), (x,), (tangent,))


@eqx.filter_jit
def _nuisance_columns(objective, x, data):
    return objective.nuisance_jacobian(x, data)


def jacobian_by_columns(objective, x, data):
    """Residuals and forward-mode Jacobian, one tangent (column) at a time.

    The same matrix as ``jax.jacfwd`` at the memory of one tangent: for the 32
    patches of a loss field, ``jacfwd`` carries 32 tangents of every pixel's
    rasteriser state at once. The image offsets' columns come together, from
    each observation's own rasterisation (`SilhouetteObjective.nuisance_jacobian`).

    Arguments:
        objective: a `SilhouetteObjective` with ``autodiff="forward"``.
        x: (space.size,) solver coordinates.
        data: its `SilhouetteData`.

    Returns:
        ``(r, J)``: (m,) residuals and the (m, space.size) Jacobian, NumPy float64.
    """
    p = objective.space.n_physics
    eye = jnp.eye(x.shape[0], dtype=x.dtype)
    pairs = [_jvp_column(objective, x, data, eye[k]) for k in range(p)]
    r = np.asarray(pairs[0][0], np.float64)  # every jvp's primal output is the residual vector
    cols = [np.asarray(t, np.float64)[:, None] for _, t in pairs]
    if objective.space.n_nuisance:
        cols.append(np.asarray(_nuisance_columns(objective, x, data), np.float64))
    return r, np.concatenate(cols, axis=1)


@eqx.filter_jit
def _rows_at(objective, x):
    curve = objective._curve(x)
    return curve.observables.time_s, curve.observables.volume_m3, curve.observables.mass_kg


@dataclasses.dataclass
class SilhouetteFit:
    """A silhouette fit's outcome.

    Attributes:
        report: the `FitReport` (values, ci95, correlation, stats, warnings; see `write_fit_json`).
        objective: the solved `SilhouetteObjective`.
        data: its `SilhouetteData`.
        silhouettes: fitted soft silhouettes, one (H, W) array per observation.
        iou: hard IoU (fitted soft > 0.5 vs mask) per observation.
        curve: dict ``time_s``, ``volume_m3``, ``mass_kg`` of the fitted run.
        observations: the observations fitted.
        image_offset: {camera name: (2,) fitted offset (dx, dy), px}; empty when not fitted.
        poses: {time_s: (4,) fitted pose (yaw_deg, x_mm, y_mm, z_mm)}; empty without a registration.
    """

    report: FitReport
    objective: SilhouetteObjective
    data: SilhouetteData
    silhouettes: list
    iou: list
    curve: dict
    observations: list
    image_offset: dict = dataclasses.field(default_factory=dict)
    poses: dict = dataclasses.field(default_factory=dict)


# The loss-field prior's default weight for silhouette fits of 128^2-pixel masks; other
# sizes scale it by 128^2 / pixels (`silhouette_smoothness`, `fit_silhouettes`).
SILHOUETTE_SMOOTHNESS = 1e-5
_SMOOTHNESS_PIXELS = 128 * 128


def silhouette_smoothness(cameras, observations) -> float:
    """The default loss-field smoothness weight of a silhouette fit.

    The misfit scales each observation by 1/area, so a Gaussian prior of a fixed
    std on neighbouring patches' log ratios weighs sigma_px^2 / (A tau^2): it falls
    with the masks' pixel count A. `SILHOUETTE_SMOOTHNESS` is the weight for 128^2
    masks; this scales it by 128^2 over the observations' mean pixel count, so that
    sharper photos do not make the same prior stronger against them.

    Arguments:
        cameras: `Camera`s by name (a dict).
        observations: the fit's `fitting.Observation`s.

    Returns:
        The weight, ``SILHOUETTE_SMOOTHNESS * 128^2 / mean(width * height)``.
    """
    pixels = np.mean([cameras[o.camera].width * cameras[o.camera].height for o in observations])
    return SILHOUETTE_SMOOTHNESS * _SMOOTHNESS_PIXELS / float(pixels)


def fit_silhouettes(
    model: wj.Model,
    base_params: wj.Params,
    cameras,
    observations,
    fit=("ks", "diffusivity"),
    *,
    method: str = "auto",
    max_steps: int = 50,
    start: dict | None = None,
    patches: SkinPatches | int | None = None,
    smoothness: float | None = None,
    sigma: float = 1.0,
    contour_weight: float = 0.0,
    multistart: int = 0,
    seed: int = 0,
    rtol: float | None = None,
    atol: float | None = None,
    cull_backfaces: bool = True,
    intervals: str = "cluster",
    cluster_px: int = 16,
    target: str = "soft",
    image_offset: bool | str = True,
    registration: Registration | None = None,
    mass=None,
    mass_sigma_kg: float | None = None,
) -> SilhouetteFit:
    """Fit parameters of a withering run to silhouettes over time.

    Arguments:
        model: the `wither_jax.Model` fitted (its file's coordinates are where the cameras see it).
        base_params: the run's `wither_jax.Params`: fix everything not fitted; the
            fitted parameters start from their values (or from ``start``).
        cameras: `Camera`s by name (a dict, or a list).
        observations: `fitting.Observation`s (``time_s``, ``camera``, ``mask``), e.g. from `load_manifest`.
        fit: parameter names (``"ks,diffusivity"``, ``("loss_field",)``, ...; see `fitting.PARAMETERS`).
        method: ``"auto"`` (LM; BFGS for loss_field), ``"lm"``, ``"gauss-newton"`` or ``"bfgs"``.
        max_steps: solver step limit.
        start: optional {name: starting value} (CLI units).
        patches: `SkinPatches` or a patch count for ``loss_field`` (default 32).
        smoothness: loss-field smoothness weight (default None: `silhouette_smoothness`,
            `SILHOUETTE_SMOOTHNESS` = 1e-5 for 128^2 masks, scaled by 128^2 / pixels).
            It is in units of the misfit, whose observations are scaled by
            1/area: as a Gaussian prior of std tau on neighbouring patches' log
            ratios against per-pixel noise sigma_px^2, it is sigma_px^2 / (A tau^2)
            for masks of A pixels. A weight of 0.01 at 128^2 charged a planted x5
            cut 16x what it gained in the silhouettes and shrank it to x1.3.
        sigma: rasteriser sharpness, squared pixels.
        contour_weight: weight of the distance-transform contour term (0: off).
        multistart: extra Latin-hypercube starts.
        seed: seed of the hypercube and of the patches.
        rtol, atol: solver tolerances (default by dtype).
        cull_backfaces: rasterise only front faces (exact for a closed, outward-wound skin; half the work).
        intervals: ``"cluster"`` (default): 95 % intervals from the cluster-robust
            covariance, residuals free to correlate within each camera's
            ``cluster_px``-square pixel tiles over all times (`fitting.solvers._uncertainty`);
            ``"gauss-newton"``: every informative pixel independent (narrower).
            Both standard errors are in ``report.stats``.
        cluster_px: tile size of the clusters, pixels.
        target: ``"soft"`` (default): each mask drawn with the rasteriser's own
            blur profile (`fitting.silhouettes.soft_target`), so the truth's silhouette fits it
            and the blur adds no curvature-dependent bias; ``"binary"``: the masks as
            they are (on a pear the blur alone moved D by -8 % and Ks by +1 %).
        image_offset: fit a sub-pixel image offset ``(dx, dy)`` per camera as a
            nuisance (default True; see the module docstring). Its values and
            intervals are in ``report.stats["image_offset"]`` (and so in
            fit.json) and in ``SilhouetteFit.image_offset``, not among the
            parameters; ``report.x`` holds the physics, then the offsets. ``"shared"``:
            one offset for every camera (photos from one lens).
        registration: a `fitting.Registration`: a rigid pose (turn about the vertical,
            translation) per listed time, fitted as a nuisance beside the physics (the fruit
            put back on the board differently each day; `fitting.initial_registration`
            starts it from the masks). Values and intervals in ``report.stats["poses"]``
            and ``SilhouetteFit.poses``. With ``registration.scale`` each time's size is a
            nuisance too, so that the physics is measured by the readings (``mass`` is then
            required) and the silhouettes give the shape, the poses and the deformation.
        mass: an optional `fitting.CurveTarget` of scale readings (``mass_kg``) fitted with
            the masks. Each block is weighted by its noise: a first fit of the masks alone
            gives the silhouettes' residual noise sigma_s; the readings' rows are then
            ``(sigma_s / sigma_m) (a m(t) - y)`` with sigma_m the readings' own uncertainty
            (their CSV column, else ``mass_sigma_kg``) and ``a`` the mesh-to-fruit mass
            ratio, eliminated as in `fitting.curves.CurveObjective`; the joint fit starts from the
            first one.
        mass_sigma_kg: the readings' one-sigma noise where the curve has no uncertainty
            column (default 0.5 g: a kitchen scale that reads whole grams).

    Returns:
        The `SilhouetteFit` (check ``report.converged`` and ``report.warnings``).

    Raises:
        WitherInputError: bad names, masks whose size differs from their camera's, unknown cameras, no observations.
    """
    from ..solvers._solve import pick_method, residuals_and_jacobian, solve

    if isinstance(cameras, (list, tuple)):
        cameras = {c.name: c for c in cameras}
    if not isinstance(cameras, dict) or not cameras or not all(isinstance(c, Camera) for c in cameras.values()):
        raise WitherInputError("cameras must be a non-empty dict (or list) of fitting.Camera")
    observations = list(observations)
    if not observations:
        raise WitherInputError("no silhouette observations to fit")
    for i, o in enumerate(observations):
        if o.camera not in cameras:
            raise WitherInputError(f"observation {i}: unknown camera {o.camera!r} (known: {', '.join(cameras)})")
        if not (math.isfinite(o.time_s) and o.time_s >= 0):
            raise WitherInputError(f"observation {i}: time_s must be finite and >= 0, got {o.time_s}")
    if intervals not in ("cluster", "gauss-newton"):
        raise WitherInputError(f"intervals must be 'cluster' or 'gauss-newton', got {intervals!r}")
    if target not in ("soft", "binary"):
        raise WitherInputError(f"target must be 'soft' or 'binary', got {target!r}")
    if not (isinstance(cluster_px, int) and cluster_px >= 1):
        raise WitherInputError(f"cluster_px must be a positive integer, got {cluster_px!r}")
    if not (isinstance(image_offset, (bool, np.bool_)) or image_offset in ("camera", "shared")):
        raise WitherInputError(f"image_offset must be True, False, 'camera' or 'shared', got {image_offset!r}")
    if registration is not None and not isinstance(registration, Registration):
        raise WitherInputError("registration must be a fitting.Registration (see fitting.initial_registration)")
    if registration is not None and registration.scale and mass is None:
        raise WitherInputError("a registration with scale=True frees each day's size, which is what the silhouettes measure "
                               "the physics by: it needs scale readings (mass=...)")
    if mass is not None and getattr(mass, "quantity", None) != "mass_kg":
        raise WitherInputError("mass must be a fitting.CurveTarget of mass (a curve with a mass column, e.g. time,mass_g)")
    if mass_sigma_kg is not None and not (math.isfinite(mass_sigma_kg) and mass_sigma_kg > 0):
        raise WitherInputError(f"mass_sigma_kg must be a positive number of kg, got {mass_sigma_kg!r}")
    if smoothness is None:
        smoothness = silhouette_smoothness(cameras, observations)
    names = tuple(n.strip() for n in fit.split(",")) if isinstance(fit, str) else tuple(fit)
    if "loss_field" in names and not isinstance(patches, SkinPatches):
        patches = make_patches(model, 32 if patches is None else int(patches), seed=seed)
    space = ParameterSpace.create(names, base_params, patches if isinstance(patches, SkinPatches) else None, start)
    method = pick_method(method, space)
    autodiff = "reverse" if method == "bfgs" else "forward"
    dtype = base_params.dt.dtype
    data = silhouette_data(cameras, observations, dtype, sigma=sigma if target == "soft" else None)
    objective = SilhouetteObjective.create(model, base_params, space, cameras, observations, sigma=sigma,
                                           contour_weight=contour_weight, smoothness=smoothness,
                                           cull_backfaces=cull_backfaces, autodiff=autodiff,
                                           image_offset=image_offset if isinstance(image_offset, str) else bool(image_offset),
                                           registration=registration)
    fspace = objective.space
    t0 = time.perf_counter()
    # The physics from its given values (0 in the solver's units), the offsets and poses from their start.
    x_start = np.concatenate([np.zeros(space.size), fspace.nuisance_start()])
    result = solve(objective, data, method=method, x0=x_start, max_steps=max_steps, multistart=multistart, seed=seed,
                   rtol=rtol, atol=atol, scale_columns=method != "bfgs")
    mass_stats = {"fitted": False}
    if mass is not None:
        # The silhouettes' noise from the masks-alone fit, then the joint fit from there.
        r1, sil1 = _residuals_and_silhouettes(dataclasses.replace(objective, autodiff="forward"), jnp.asarray(result.x, dtype), data)
        r1 = np.asarray(r1, np.float64)[: r1.shape[0] - objective.n_extra]
        n_inf = _informative_pixels([np.asarray(s) for s in sil1], data)
        sigma_s = math.sqrt(float(r1 @ r1) / max(n_inf - fspace.size, 1))
        sigma_m = (np.asarray(mass.sigma, np.float64) if mass.sigma is not None
                   else np.full(mass.n, 5e-4 if mass_sigma_kg is None else float(mass_sigma_kg)))
        data = dataclasses.replace(data, mass_times_s=jnp.asarray(mass.times_s, dtype), mass_kg=jnp.asarray(mass.values, dtype),
                                   mass_weights=jnp.asarray(sigma_s / sigma_m, dtype))
        first = result
        x0 = np.array(first.x)
        if registration is not None and registration.scale:
            x0[: space.size] = 0.0  # the masks alone hardly measure the physics here: restart it from the given values
        result = solve(objective, data, method=method, x0=x0, max_steps=max_steps, seed=seed,
                       rtol=rtol, atol=atol, scale_columns=method != "bfgs")
        mass_stats = {"fitted": True, "n_readings": mass.n, "source": mass.source, "sigma_kg": sigma_m.tolist(),
                      "sigma_from": "the curve's uncertainty column" if mass.sigma is not None else "mass_sigma_kg",
                      "silhouette_noise": sigma_s, "masks_alone_steps": first.num_steps,
                      "masks_alone_values": dict(zip(space.labels(), np.asarray(space.values(jnp.asarray(first.x[: space.size], dtype)), np.float64).tolist())),
                      **({"masks_alone_note": "each later day's size was free: the masks alone hardly measure the physics, "
                          "the joint fit started the physics from the given values"} if registration is not None and registration.scale else {})}
    x = jnp.asarray(result.x, dtype)
    fwd = dataclasses.replace(objective, autodiff="forward")
    sil = [np.asarray(s, np.float64) for s in _soft_all(fwd, x)]
    iou = [float(((s > 0.5) & (np.asarray(m) > 0.5)).sum() / max(((s > 0.5) | (np.asarray(m) > 0.5)).sum(), 1))
           for s, m in zip(sil, data.masks)]
    n_eff = _informative_pixels(sil, data) + data.n_mass  # a scale reading is one informative row
    warnings = []
    p = space.size  # the physics
    n_total = fspace.size  # and the offsets and poses
    labels = fspace.labels()
    if "loss_field" in space.names:
        # Many columns: one tangent at a time. The prior's rows stay in J, so the
        # covariance is the regularised (posterior) one, and sigma^2 comes from
        # the silhouettes' rows alone.
        r, jac = jacobian_by_columns(fwd, x, data)
        n_prior = objective.n_extra
        r_data = r[: len(r) - n_prior]
    else:
        # The solver's own evaluation at its last accepted step (else the same compiled program once more).
        r, jac = ((result.evaluation["residuals"], result.evaluation["jac"]) if result.evaluation is not None
                  else residuals_and_jacobian(fwd, x, data))
        r, jac = np.asarray(r, np.float64), np.asarray(jac, np.float64)
        r_data = r
    dof = n_eff - n_total
    sigma2 = float(r_data @ r_data) / dof if dof > 0 else float("nan")
    # Both covariances; the report's intervals use the one asked for.
    meat, n_clusters = cluster_meat(jac, r, objective.row_clusters(data, cluster_px))
    robust = intervals == "cluster" and n_clusters >= 2 * n_total
    if intervals == "cluster" and not robust:
        warnings.append(f"only {n_clusters} informative {cluster_px}-px tiles for {n_total} parameters: Gauss-Newton intervals "
                        "(outline pixels counted as independent; likely too narrow)")
    jtj = jac.T @ jac
    cond, identifiable, se, corr = gauss_newton_uncertainty(jac, sigma2, labels, "the silhouettes", warnings,
                                                            meat=meat if robust else None, jtj=jtj)
    se_gn, se_cluster = (standard_errors(covariance(jtj, sigma2, m)) for m in (None, meat))
    # The physics' intervals from the full covariance (offsets marginalised).
    phys_result = dataclasses.replace(result, x=np.asarray(result.x)[:p])
    values, ci = parameter_intervals(space, x[:p], phys_result, se[:p], identifiable, warnings)
    offsets, offset_stats = _offset_report(fspace, np.asarray(result.x, np.float64), se, corr)
    poses, pose_stats = _pose_report(fspace, np.asarray(result.x, np.float64), se)
    if "loss_field" in space.names:
        warnings.append("loss_field intervals leave out the fit mesh's own error: they do not cover the mesh-to-mesh "
                        "spread (benchmarks/RESULTS.md, 'Planted cut')")
    if "diffusivity" in space.names:
        warnings.append("the diffusivity interval leaves out the fit mesh's own error: D barely moves the outline, so "
                        "the fit mesh's resolution biases it by more than the interval (benchmarks/RESULTS.md, "
                        "'Mesh response of the outline')")
    t_rows, v_rows, m_rows = (np.asarray(a, np.float64) for a in _rows_at(fwd, x))
    n_obs = len(observations)
    stats = {
        **solver_stats(result),
        "wall_s_total": time.perf_counter() - t0,
        "n_observations": n_obs,
        "n_pixels": int(sum(int(np.asarray(m).size) for m in data.masks)),
        "n_informative_pixels": n_eff,
        "target": target,
        "intervals": "cluster" if robust else "gauss-newton",
        "cluster_px": cluster_px,
        "n_clusters": n_clusters,
        "stderr_gauss_newton": se_gn[:p].tolist(),
        "stderr_cluster_robust": se_cluster[:p].tolist(),
        "n_params": p,
        "n_nuisance": fspace.n_nuisance,
        "image_offset": offset_stats,
        "poses": pose_stats,
        "mass": mass_stats,
        "ssr": float(r @ r),
        "loss_1_minus_iou": [1.0 - v for v in iou],
        "mean_iou": float(np.mean(iou)),
        "condition_number": cond,
        "identifiable": identifiable,
        "n_steps_simulated": objective.n_steps,
        "sigma_px2": objective.sigma,
        "contour_weight": objective.contour_weight,
        "smoothness": objective.smoothness,
        "dtype": str(jnp.dtype(dtype)),
    }
    report = FitReport(names=list(space.names), labels=labels, x=np.asarray(result.x), values=values, ci95=ci,
                       stderr_x=se, correlation=corr, condition_number=cond, identifiable=identifiable, warnings=warnings,
                       converged=bool(result.converged), stats=stats, fitted_times_s=t_rows, fitted_values=v_rows,
                       residuals=r, predicted=np.interp(np.asarray(data.times_s), t_rows, v_rows))
    return SilhouetteFit(report=report, objective=objective, data=data, silhouettes=sil, iou=iou,
                         curve={"time_s": t_rows, "volume_m3": v_rows, "mass_kg": m_rows}, observations=observations,
                         image_offset=offsets, poses=poses)


def _informative_pixels(silhouettes, data: SilhouetteData) -> int:
    """Pixels that carry information: the soft prediction or the mask's outline within the boundary band."""
    n = 0
    for s, m in zip(silhouettes, data.masks):
        s = np.asarray(s)
        n += int((((s > 0.01) & (s < 0.99)) | mask_outline(np.asarray(m) > 0.5)).sum())
    return n


def _pose_report(space: FitSpace, x, se):
    """The fitted poses by time and their fit.json entry (values, 95 % intervals, standard errors)."""
    reg = space.registration
    if reg is None:
        return {}, {"fitted": False}
    j0 = space.n_physics + space.n_offset
    comps = reg.components
    k = len(comps)
    poses, entries = {}, []
    for n, t in enumerate(reg.times_s):
        j = slice(j0 + k * n, j0 + k * (n + 1))
        v, s_ = x[j], se[j]
        poses[t] = v[-len(POSE_COMPONENTS):].copy()  # the rigid pose; a fitted size is in the entries
        entries.append({"time_s": t, "time_days": t / 86400, **{c: float(a) for c, a in zip(comps, v)},
                        **({"scale": float(np.exp(v[0]))} if reg.scale else {}),
                        "ci95": {c: [float(a - Z95 * b), float(a + Z95 * b)] for c, a, b in zip(comps, v, s_)},
                        "stderr": {c: float(b) for c, b in zip(comps, s_)}})
    size = (" The silhouettes' size at each time was fitted too (log_scale, scale: a factor about the pivot, before "
            "the turn): it is not used to measure the physics." if reg.scale else "")
    return poses, {"fitted": True, "convention": "the fruit at each time moved from the reference frame: a turn of "
                   "yaw_deg about the vertical axis through the pivot, then a translation (x_mm, y_mm, z_mm) along "
                   "(e1, e2, axis)." + size, "axis": list(reg.axis), "scale": bool(reg.scale), "times": entries}


def _offset_report(space: FitSpace, x, se, corr):
    """The fitted offsets by camera and their fit.json entry (values, 95 % intervals, standard errors, px)."""
    p = space.n_physics
    if not space.n_offset:
        return {}, {"fitted": False}
    cams, offsets = {}, {}
    for k, name in enumerate(space.offset_cameras):
        j = slice(p + 2 * k, p + 2 * k + 2)
        v, s_ = x[j], se[j]
        offsets[name] = v.copy()
        cams[name] = {"value_px": v.tolist(), "ci95_px": [[float(a - Z95 * b), float(a + Z95 * b)] for a, b in zip(v, s_)],
                      "stderr_px": s_.tolist(),
                      "max_abs_correlation_with_physics": float(np.max(np.abs(corr[j, :p])))}
    return offsets, {"fitted": True, "convention": "pixels, x right, y down: each camera's fitted principal-point "
                     "correction, added to its principal_offset (the projected model moves by it)", "cameras": cams}


def plot_overlays(out_dir, fit: SilhouetteFit, filename: str = "silhouette_overlay.png") -> list[str]:
    """One panel per observation: target mask (grey) and the fitted silhouette's 0.5 outline (red)."""
    from pathlib import Path

    obs = fit.observations
    cams = sorted({o.camera for o in obs}, key=[o.camera for o in obs].index)
    times = sorted({o.time_s for o in obs})
    fig, axes = agg_subplots(len(cams), len(times), figsize=(2.2 * len(times), 2.3 * len(cams)), dpi=100, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for i, o in enumerate(obs):
        ax = axes[cams.index(o.camera), times.index(o.time_s)]
        ax.imshow(np.asarray(fit.data.masks[i]) > 0.5, cmap="gray_r", vmin=0, vmax=2.5, interpolation="nearest")
        ax.contour(fit.silhouettes[i], levels=[0.5], colors="red", linewidths=0.8)
        ax.set_title(f"{o.camera}, {o.time_s / 86400:.3g} d\nIoU {fit.iou[i]:.3f}", fontsize=7)
    fig.tight_layout()
    fig.savefig(Path(out_dir) / filename)
    return [filename]
