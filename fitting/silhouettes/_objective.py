"""The residuals of a silhouette fit (`SilhouetteObjective`) and their structured Jacobian.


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
* for ``loss_multiplier``, the patch smoothness residuals of
  `fitting.parameters.smoothness_residuals`.

Image offsets (a nuisance, on by default: `NuisanceOptions`' ``image_offset``): every camera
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

Forward-mode Jacobian with nuisances: an observation depends on its camera's
offset and its time's pose alone (its *local* nuisances), and the rollout on
none, so instead of ``p + n_nuisance`` tangents through everything
(``jax.jacfwd``), the residuals carry a custom JVP: ``p`` tangents through the
rollout, ``p + n_local`` through each observation's rasterisation (the same
matrix, checked against ``jacfwd`` and finite differences in
``tests/test_image_offset.py`` and ``tests/test_registration.py``). The
observations of cameras of one image size are rasterised in one `jax.lax.map`
(compiled once per size, the cameras among its inputs).

"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import wither_jax as wj
from jaxtyping import Array, Float
from wither_jax import WitherInputError

from ._camera import Camera
from ..curves._objective import projected_scale
from ..parameters._patches import smoothness_residuals
from ._raster import edge_adjacency, pair_capacity, soft_silhouette, tile_pairs
from ._registration import Registration, apply_pose
from ._options import image_offset_mode
from ._space import FitSpace, SilhouetteData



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
        if self.smoothness > 0 and self.space.patches is not None and "loss_multiplier" in self.space.names:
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
        data_rows = data.weights[i] * data.pick(i, s - data.masks[i])
        contour_rows = math.sqrt(self.contour_weight) * data.pick(i, s * data.dist[i]) if self.contour_weight > 0 else None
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
        return smoothness_residuals(self.space.patches, x[self.space.slices()["loss_multiplier"]], self.smoothness)

    def plain_residuals(self, x: Float[Array, " p"], data: SilhouetteData) -> Float[Array, " m"]:
        """`residuals` without the structured forward-mode rule (plain JAX through everything)."""
        return self.residuals_and_silhouettes(x, data)[0]

    def residuals_and_silhouettes(self, x: Float[Array, " p"], data: SilhouetteData) -> tuple[Float[Array, " m"], list]:
        """`plain_residuals` and the soft silhouettes they came from (one rollout)."""
        return self.residuals_on(self._curve(x), x, data)

    def residuals_on(self, curve, x: Float[Array, " p"], data: SilhouetteData) -> tuple[Float[Array, " m"], list]:
        """`residuals_and_silhouettes` on a rollout already run (`curve`, of ``x``'s physics or any other):
        only ``x``'s offsets and poses move the silhouettes; its physics is not rolled out again."""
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
            js = data.pick_rows(i, jacs[i].reshape(-1, self.n_local))  # (rows, n_local)
            keep = np.flatnonzero(idx >= 0)
            full = jnp.zeros((js.shape[0], n), js.dtype).at[:, idx[keep] - p].set(js[:, keep])
            d = data.weights[i] * full
            cr = (math.sqrt(self.contour_weight) * data.pick(i, data.dist[i])[:, None] * full
                  if self.contour_weight > 0 else None)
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
        if data.rows is not None:
            per_obs = [ids[np.asarray(r)] for ids, r in zip(per_obs, data.rows)]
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
            sigma, contour_weight, smoothness, cull_backfaces: as in `LossOptions`.
            autodiff: ``"forward"`` (jvp/jacfwd) or ``"reverse"`` (the rasteriser's VJP).
            aggregate: the rasteriser's aggregation (`soft_silhouette`).
            pair_margin: the rasteriser's pair list is this times the rest mesh's pairs (a
                drying fruit's outline needs fewer; more than the list holds takes the
                rasteriser's exact, slow path). Padding costs its share of the pair work
                (benchmarks/RESULTS.md, soft rasteriser).
            image_offset: True (or ``"camera"``): a 2D image offset per observed camera;
                ``"shared"``: one for all cameras (one lens); False (or ``"none"``): none (module docstring).
            registration: the `fitting.Registration` of times whose rigid pose is fitted, or None.
            fit_mass_scale: eliminate the mesh-to-fruit mass ratio of scale readings (else 1).

        Returns:
            The `SilhouetteObjective`.
        """
        physics = space.physics if isinstance(space, FitSpace) else space
        image_offset = image_offset_mode(image_offset)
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
            seen = [n for n in names if names.index(n) in cam_index] if image_offset == "camera" else []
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
                   smoothness=float(smoothness) if "loss_multiplier" in space.names else 0.0,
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
        ds = data.pick_rows(i, ds.reshape(p + nl, -1).T)  # (rows, p + nl)
        ts = ds @ jnp.concatenate([tx[:p], objective.local_values(tx, i)])  # d S / d x . tx
        d, cr = objective._rows(i, s, data)
        td = data.weights[i] * ts
        tc = None if cr is None else math.sqrt(objective.contour_weight) * data.pick(i, data.dist[i]) * ts
        per_obs.append(((d, td), None if cr is None else (cr, tc)))
    mass = None
    if data.n_mass:
        mass = jax.jvp(lambda m: objective.mass_rows(m, data), (mpred,), (dmpred.T @ tx[:p],))
    prior = None if not objective.n_extra else jax.jvp(objective._prior, (x,), (tx,))
    pick = lambda pair, k: None if pair is None else pair[k]  # noqa: E731
    r = objective._assemble([(d[0], pick(cr, 0)) for d, cr in per_obs], pick(prior, 0), pick(mass, 0))
    t = objective._assemble([(d[1], pick(cr, 1)) for d, cr in per_obs], pick(prior, 1), pick(mass, 1))
    return r, t



@eqx.filter_jit
def _soft_all(objective, x):
    return objective.silhouettes(x)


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
    patches of a loss-multiplier field, ``jacfwd`` carries 32 tangents of every pixel's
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
