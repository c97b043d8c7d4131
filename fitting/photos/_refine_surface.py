"""A rest surface refined against its silhouettes: a smooth star-shaped surface fitted to masks.

The visual hull (`fitting.visual_hull`) is the *largest* shape its masks allow: between the
views it keeps the wedges of the cones that no camera carved away, so with 6-8 views its volume
is well above the fruit's. A fruit's surface is smooth, which the hull does not know. Here the
surface is a radius about a centre, written in spherical harmonics up to a degree (so no wedge
narrower than ~180°/degree can be held), started from a least-squares fit to the hull's vertices
and then fitted to the same masks by the differentiable rasteriser (`fitting.silhouettes.soft_silhouette`)
with Levenberg-Marquardt (optimistix), the higher degrees damped by their Laplace-Beltrami
eigenvalue l(l + 1). What the masks do not constrain, the smoothness fills in: the hull's wedges
go, its foot on the board stays roughly flat. A concavity no silhouette shows (a stem cavity)
stays filled, as in the hull.

The harmonic basis is `fitting.photos._harmonics`'.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int
from wither_jax import WitherInputError

from ..silhouettes._camera import Camera
from ..silhouettes._raster import edge_adjacency, hard_silhouette, pair_capacity, soft_silhouette, tile_pairs
from ..silhouettes._registration import SCALED_POSE_COMPONENTS, Registration, apply_pose, initial_registration
from ..silhouettes._loss import outline_distance, soft_target
from ..solvers._solve import solve
from ._harmonics import harmonic_basis, vertex_areas

#: Levenberg-Marquardt's rtol and atol (on the coefficients, in mean radii, and on the summed squared residuals).
#: The surface is a start and a rest mesh, its degree's own error ~1 mm: at 1e-3 (a step under ~0.03 mm) the
#: pear's 6 x 3 refinements stopped in 16-20 steps or at the 50-step limit where 1e-5 ran to the limit every
#: time (30 / 60 / 31 s against 142 / 63 / 86 s), and its Ks moved by at most 0.31 points (benchmarks/RESULTS.md).
TOLERANCE = 1e-3


#: Tangents pushed through a view's rasteriser at once (`jax.lax.map`'s batch): all 126 of degree 10 at once
#: spill the per-pixel tangent gathers out of cache. One view of the pear's 8 x 6 photos, medians of 15
#: interleaved: 48 ms all at once, 19.9 / 14.9 / 18.6 / 33.6 ms in batches of 4 / 8 / 16 / 32 (benchmarks/RESULTS.md).
TANGENT_BATCH = 8


@dataclasses.dataclass(frozen=True)
class RefinedSurface:
    """What `refine_surface` reached.

    Attributes:
        mesh: the refined surface, a watertight ``trimesh.Trimesh`` (world frame, metres).
        initial_volume_m3, volume_m3: the volume before (the harmonic fit to the given surface)
            and after fitting the silhouettes (and the floor).
        below_floor_m3: the volume the fit had below ``floor_z``, moved onto it (0 without a floor).
        registration: the fitted pose of every later time (a `Registration` whose ``start`` is
            the fit and whose ``pivot`` is the one used: pass it on to `fit_silhouettes`).
        scales: per registered time, the fruit's fitted linear size against the reference time's.
        iou_before, iou_after: the hard silhouettes' IoU with each observation, before and after.
        converged, result, num_steps: the solver's report.
        degree: the harmonics' degree.
        band: the band (pixels about each mask's outline) the solution was fitted on, or None
            where every pixel was (asked for, or the band's check failed: see `refine_surface`).
    """

    mesh: object
    initial_volume_m3: float
    volume_m3: float
    below_floor_m3: float
    registration: Registration | None
    scales: dict
    iou_before: tuple
    iou_after: tuple
    converged: bool
    result: str
    num_steps: int
    degree: int
    band: float | None


def _hard_iou(per_view_vertices, faces, cameras, masks) -> tuple:
    out = []
    for v, cam, m in zip(per_view_vertices, cameras, masks):
        h = np.asarray(hard_silhouette(v, faces, cam, cull_backfaces=True))
        out.append(float((h & m).sum() / max((h | m).sum(), 1)))
    return tuple(out)


#: The turns (degrees) each later day's start is chosen from when the masks set it (`refine_surface`).
TURN_SEARCH_DEG = tuple(float(t) for t in range(-45, 46, 5))


def _start_turns(z0, placed, faces, cameras, masks, slot, yaw_index) -> np.ndarray:
    """``z0`` with each registered time's turn (entry ``yaw_index[j]`` for time slot j) set to the one of
    `TURN_SEARCH_DEG` whose posed start surface overlaps that time's masks best (mean hard IoU); on a tie,
    the turn it had. A fit started at 0 lands in a wrong minimum for turns of ~20 deg on a pear (measured:
    turns 16-22 deg off, benchmarks/RESULTS.md). Where no turn changes the overlap the start is kept; a
    near-round fruit may start anywhere its overlap is best, and its fitted turn is then reported as not
    identified (`fit_silhouettes`)."""
    z0 = np.array(z0, np.float64)
    for j, index in enumerate(yaw_index):
        views = [k for k in range(len(masks)) if slot[k] == j]

        def overlap(yaw):
            z = z0.copy()
            z[index] = yaw
            return float(np.mean(_hard_iou([placed(z, k) for k in views], faces, [cameras[k] for k in views], [masks[k] for k in views])))

        start = float(z0[index])
        scored = [(overlap(y), -abs(y - start), y) for y in (start, *TURN_SEARCH_DEG)]
        z0[index] = max(scored)[2]
    return z0


def radial_change(rest, later, dirs) -> np.ndarray:
    """How a model's skin changes its radius along each direction: ``(N,)`` factors on ``dirs``.

    Each surface's radius along a direction is the distance from its vertex mean to where the
    ray that way leaves it (so a move changes nothing); the factor is the later radius over the
    rest radius.

    Arguments:
        rest, later: closed ``trimesh.Trimesh`` skins of a model at the reference time and at a
            later one (a rollout's positions on its skin faces), each star-shaped about its vertex mean.
        dirs: (N, 3) unit directions.

    Returns:
        (N,) positive factors.

    Raises:
        WitherInputError: a ray that leaves a surface nowhere (not closed, or not star-shaped there).
    """
    dirs = np.asarray(dirs, np.float64)

    def radius(mesh):
        v = np.asarray(mesh.vertices, np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise WitherInputError(f"a shape change needs finite (M, 3) skin vertices, got an array of shape {v.shape}")
        tri = v[np.asarray(mesh.faces)] - v.mean(axis=0)  # (F, 3, 3) about the centre
        # Moller-Trumbore for rays from the centre: what depends on the face alone, once.
        e1, e2, s0 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], -tri[:, 0]
        q = np.cross(s0, e1)
        t_num = np.einsum("fk,fk->f", e2, q)
        out = np.zeros(len(dirs))
        for start in range(0, len(dirs), 64):  # 64 rays at a time
            d = dirs[start:start + 64]
            p = np.cross(d[:, None, :], e2)
            det = np.einsum("rfk,fk->rf", p, e1)
            ok = np.abs(det) > 1e-30
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            u = np.einsum("rfk,fk->rf", p, s0) * inv
            w = (d @ q.T) * inv
            t = t_num * inv
            hit = ok & (u >= -1e-9) & (w >= -1e-9) & (u + w <= 1 + 1e-9) & (t > 0)  # edges and corners count
            out[start:start + 64] = np.where(hit, t, 0.0).max(axis=1)  # the last exit: a star-shaped surface's radius
        if not np.all(out > 0):
            raise WitherInputError(f"{int(np.sum(out <= 0))} of {len(dirs)} rays from a shape change's skin centre leave it nowhere: "
                                   "not a closed surface about its centre")
        return out

    return radius(later) / radius(rest)


def _band_rows(masks, band: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Each mask's pixels within ``band`` pixels of its outline (every pixel if None), as flat
    indices padded to one length: ``(rows, weights)``, (views, L) each, weight 0 on the padding."""
    picked = []
    for m in masks:
        m = np.asarray(m, bool)
        idx = np.flatnonzero(outline_distance(m) <= band) if band is not None and m.any() and not m.all() else np.arange(m.size)
        picked.append(idx)
    rows = np.zeros((len(picked), max(len(i) for i in picked)), np.int32)
    weights = np.zeros(rows.shape)
    for k, idx in enumerate(picked):
        rows[k, :len(idx)], weights[k, :len(idx)] = idx, 1.0
    return rows, weights


def _fitted_outside(build, masks, rows, weights, z, targets, dtype) -> bool:
    """Whether every pixel outside the fitted ``rows`` has exactly zero residual at ``z`` (every
    view's silhouette saturated and equal to its target there), so that ``z`` fits every pixel.
    ``build(rows, weights)`` makes the objective on those rows."""
    every, ones = _band_rows(masks, None)
    r = np.asarray(eqx.filter_jit(build(every, ones).plain_residuals)(jnp.asarray(z, dtype), targets))
    r = r[: every.size].reshape(every.shape)
    fitted = np.zeros(every.shape, bool)
    view, _ = np.nonzero(weights > 0)
    fitted[view, rows[weights > 0]] = True  # the padding (weight 0) marks nothing
    return not np.any(r[~fitted])


class _Start(eqx.Module):
    """The solver's start (what `fitting.solvers.solve` reads of a parameter space)."""

    start: Float[Array, " p"]

    @property
    def size(self) -> int:
        return int(self.start.shape[0])


class _SurfaceObjective(eqx.Module):
    """Residuals of the harmonic surface against every view's target silhouette: ``residuals(z, targets)``.

    ``z`` holds the radius's coefficients (in mean radii), then per registered time its
    ``SCALED_POSE_COMPONENTS``. Each view's silhouette depends on the coefficients and its own
    time's pose only, so the Jacobian is built view by view from those tangents
    (`value_and_jacobian`, which the solver reads).
    """

    space: _Start
    basis: Float[Array, "N n_a"]
    dirs: Float[Array, "N 3"]
    centre: Float[Array, " 3"]
    frame: Float[Array, "4 3"]
    penalty: Float[Array, " n_a"]
    change: Float[Array, "slots N"]  # per registered time, the radial factor its shape has against the reference's (1: a similarity)
    cameras: Camera  # stacked: a leading view axis on every array
    rows: Int[Array, "views L"]  # each view's fitted pixels (flat indices; `_band_rows`)
    row_weight: Float[Array, "views L"]  # 1, or 0 on the padding that makes the views' rows equal in number
    slots: Array
    is_ref: Array
    faces: Array
    adjacency: Array
    scale: float = eqx.field(static=True)
    n_local: int = eqx.field(static=True)
    n_slots: int = eqx.field(static=True)
    pairs: int = eqx.field(static=True)
    sigma: float = eqx.field(static=True)

    @property
    def n_a(self) -> int:
        return int(self.basis.shape[1])

    def vertices(self, a):
        """The surface's (N, 3) vertices for coefficients ``a`` (the reference time's frame)."""
        return self.centre + self.scale * (self.basis @ a)[:, None] * self.dirs

    def locals(self, z):
        """(times, n_local) each registered time's size and pose in ``z`` (one row of zeros if none)."""
        return z[self.n_a:].reshape(self.n_slots, self.n_local) if self.n_slots else jnp.zeros((1, self.n_local), z.dtype)

    def view(self, v, loc, cam, ref, k):
        """The soft silhouette of vertices ``v`` as ``cam`` sees them at registered time slot ``k``: unless
        ``ref``, their radii scaled by that time's shape change and the whole posed by ``loc``."""
        changed = self.centre + (v - self.centre) * self.change[k][:, None]
        posed = jnp.where(ref, v, apply_pose(changed, loc, self.frame))
        return soft_silhouette(posed, self.faces, cam, sigma=self.sigma, max_pairs=self.pairs, cull_backfaces=True,
                               autodiff="forward", adjacency=self.adjacency)

    def plain_residuals(self, z, targets):
        """Every view's fitted pixels (``rows``, weighted) minus its target's, then the smoothness rows
        (plain JAX)."""
        v, locs = self.vertices(z[:self.n_a]), self.locals(z)
        rows = jax.lax.map(lambda a: (self.view(v, locs[a[2]], a[0], a[3], a[2]) - a[1]).reshape(-1)[a[4]] * a[5],
                           (self.cameras, targets, self.slots, self.is_ref, self.rows, self.row_weight))
        return jnp.concatenate([rows.reshape(-1), self.penalty * z[:self.n_a]])

    def residuals(self, z, targets):
        """The residuals (`plain_residuals`); their Jacobian is `value_and_jacobian`'s."""
        return self.plain_residuals(z, targets)

    def value_and_jacobian(self, z, targets):
        """``(r, J)``: `plain_residuals` and their (m, p) Jacobian, assembled view by view.

        Each view's silhouette depends on the coefficients and its own time's pose only: its rows'
        derivatives are pushed forward from the primal once (the shape's n_a tangents and the pose's
        n_local, `TANGENT_BATCH` at a time) and placed in their columns, without a contraction with
        the identity (what ``jax.jacfwd`` of a rule ``J @ t`` would cost: m p^2).
        """
        n_a, nl = self.n_a, self.n_local
        v, locs = self.vertices(z[:n_a]), self.locals(z)
        dv = self.scale * self.basis.T[:, :, None] * self.dirs[None]  # d vertices / d a_j: (n_a, N, 3)
        t_v = jnp.concatenate([dv, jnp.zeros((nl,) + v.shape, v.dtype)])
        t_loc = jnp.concatenate([jnp.zeros((n_a, nl), z.dtype), jnp.eye(nl, dtype=z.dtype)])

        def one(args):
            cam, target, k, ref, px, w = args
            f = lambda q, loc: self.view(q, loc, cam, ref, k)  # noqa: E731
            s, f_t = jax.linearize(f, v, locs[k])  # the primal once, then its linear map per tangent
            ds = jax.lax.map(lambda t: f_t(*t), (t_v, t_loc), batch_size=TANGENT_BATCH)
            return (s - target).reshape(-1)[px] * w, jnp.swapaxes(ds.reshape(n_a + nl, -1)[:, px] * w, 0, 1)

        # (views, L) and (views, L, n_a + n_local)
        rows, drows = jax.lax.map(one, (self.cameras, targets, self.slots, self.is_ref, self.rows, self.row_weight))
        n_rows = rows.shape[0] * rows.shape[1]
        slot = jax.nn.one_hot(self.slots, self.n_slots, dtype=drows.dtype)  # a reference view's pose rows are 0
        poses = (slot[:, None, :, None] * drows[:, :, None, n_a:]).reshape(n_rows, self.n_slots * nl)
        jac = jnp.concatenate([jnp.concatenate([drows[:, :, :n_a].reshape(n_rows, n_a), poses], axis=1),
                               jnp.concatenate([jnp.diag(self.penalty), jnp.zeros((n_a, self.n_slots * nl), drows.dtype)], axis=1)])
        return jnp.concatenate([rows.reshape(-1), self.penalty * z[:n_a]]), jac


def refine_surface(surface, cameras: dict, observations: Sequence, *, registration: Registration | None = None,
                   degree: int = 6, sigma: float = 1.0, smoothness: float = 1e-3, subdivisions: int = 3,
                   max_steps: int = 50, floor_z: float | None = None, band: float | None = 8.0,
                   shape_change: Mapping | None = None) -> RefinedSurface:
    """Fit a smooth star-shaped surface to the silhouettes of every observation, from ``surface``.

    The reference time's observations (the earliest, where the surface was carved) see the
    surface as it is; every later time's see it scaled about the pivot (the fruit has dried
    a little) and posed (put back on the board differently): 5 nuisances a time, fitted beside
    the surface's coefficients. Many days' views constrain the shape where one day's cones
    leave wedges; the per-time scale keeps their shrinkage out of the shape.

    Arguments:
        surface: a closed ``trimesh.Trimesh`` (e.g. the visual hull), star-shaped about its
            centroid (every ray from there leaves it once: true of apples, pears, plums).
        cameras: `fitting.Camera`s by name, all of one image size (e.g. `photo_observations`'
            crops), world frame = the surface's.
        observations: `fitting.Observation`s (their masks at their cameras' sizes).
        registration: the times to pose and where they start; default `initial_registration`
            (every time but the earliest), its pivot set to the surface's centroid.
        degree: the harmonics' largest degree (6: 49 coefficients).
        sigma: the rasteriser's sharpness, squared pixels (as `fit_silhouettes`).
        smoothness: weight of the Laplace-Beltrami penalty ``l(l+1) a_lm^2`` on the radius's
            coefficients (radius in units of the mean radius), against the per-pixel residuals.
        subdivisions: the icosphere's subdivisions carrying the surface (3: 642 vertices, whose
            outline is within ~0.05 px of the smooth surface's at 128 px).
        max_steps: Levenberg-Marquardt's step limit.
        floor_z: the height of the plane the fruit stands on (world z; the board's 0 for photos):
            after the fit, vertices below it are moved onto it. No camera above the board sees
            there, and the fruit cannot be there (on the test photos the fit's smooth surface
            sagged 3 mm through the board). None: left as fitted.
        band: fit only the pixels within this many pixels of each mask's outline (None: every
            pixel). The others are saturated (0 or 1, beyond the rasteriser's cutoff of
            ``sqrt(20 sigma)`` px) wherever the fitted outline stays within ``band`` less the
            cutoff of the mask's, and so add nothing to the loss or its gradient; that is checked
            at the solution, and if any of them is not exactly fitted the fit goes on with every
            pixel. On the 8 x 6 photos of `benchmarks/bench_photos.py` the default band holds
            about a quarter of the pixels, and the fit reaches the same surface in half the time.
        shape_change: per registered time, ``(rest, later)``: a model's skins (closed
            ``trimesh.Trimesh``) at the reference time and at that time (a rollout's). That
            time's surface is then the reference's with each direction's radius changed as the
            model's (`radial_change`, over the model's linear size from its volumes, so that the
            fitted size stays a linear size from the volume), before its fitted size and
            pose: a fruit that shrinks faster at its neck than at its body is not a similarity
            of its first shape, and a similarity fitted to it is pulled to the neck's size.
            Times left out (or None) are similarities.

    Returns:
        A `RefinedSurface`.

    Raises:
        WitherInputError: no observations, a camera missing or of another size, a mask not of
            its camera's size, or a fit that folds the surface through its centre.
    """
    import trimesh

    obs = list(observations)
    if not obs:
        raise WitherInputError("no observations to refine the surface against")
    for o in obs:
        if o.camera not in cameras:
            raise WitherInputError(f"observation at t = {o.time_s:g} s names camera {o.camera!r}, which is not given")
        cam = cameras[o.camera]
        if np.shape(o.mask) != (cam.height, cam.width):
            raise WitherInputError(f"{o.mask_path}: mask is {np.shape(o.mask)[1]}x{np.shape(o.mask)[0]} but camera {o.camera!r} is {cam.width}x{cam.height}")
    sizes = {(cameras[o.camera].width, cameras[o.camera].height) for o in obs}
    if len(sizes) > 1:
        raise WitherInputError(f"the cameras have {len(sizes)} image sizes; refine_surface needs one (crop with fitting.photos.fit_view)")
    dtype = jnp.zeros(()).dtype
    centre = np.asarray(surface.centroid, np.float64)
    search_turns = registration is None
    if registration is None and len({float(o.time_s) for o in obs}) > 1:
        registration = initial_registration(cameras, obs, pivot=tuple(centre))
    times = registration.times_s if registration is not None else ()
    if registration is not None and registration.pivot is None:
        registration = dataclasses.replace(registration, pivot=tuple(centre))
    frame = registration.frame(np.asarray(surface.vertices)) if registration is not None else np.zeros((4, 3))

    rel = np.asarray(surface.vertices, np.float64) - centre
    radius = np.linalg.norm(rel, axis=1)
    scale = float(radius.mean())
    sphere = trimesh.creation.icosphere(subdivisions=int(subdivisions))
    dirs = np.asarray(sphere.vertices, np.float64)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    faces = np.asarray(sphere.faces, np.int32)
    basis, degs = harmonic_basis(dirs, vertex_areas(dirs, faces), degree)
    # Start: the harmonics' least-squares fit to the given surface's radius along each sphere
    # direction (its nearest vertex's, by direction), in units of the mean radius.
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(rel / radius[:, None]).query(dirs)
    a0 = np.linalg.lstsq(basis, radius[nearest] / scale, rcond=None)[0]
    n_a, n_local = basis.shape[1], len(SCALED_POSE_COMPONENTS)
    change = np.ones((max(len(times), 1), len(dirs)))
    for t, (rest_v, later_v) in (shape_change or {}).items():
        if float(t) not in times:
            raise WitherInputError(f"shape_change names t = {float(t):g} s, which is not a registered time")
        volumes = abs(float(later_v.volume)) / abs(float(rest_v.volume))  # so that the fitted size stays the volume's
        change[times.index(float(t))] = radial_change(rest_v, later_v, dirs) / volumes ** (1 / 3)
    local0 = np.asarray(registration.with_scale().start, np.float64).reshape(-1) if times else np.zeros(0)
    z0 = np.concatenate([a0, local0])

    slot = np.array([times.index(float(o.time_s)) if float(o.time_s) in times else -1 for o in obs])
    B, D = jnp.asarray(basis, dtype), jnp.asarray(dirs, dtype)
    c = jnp.asarray(centre, dtype)

    def shape(a):
        return c + scale * (B @ a)[:, None] * D

    def placed(v, z, k):
        """The reference surface's vertices ``v`` as observation ``k``'s camera sees them (changed and posed by ``z``)."""
        if slot[k] < 0:
            return np.asarray(v)
        v = centre + (np.asarray(v) - centre) * change[slot[k]][:, None]
        return np.asarray(apply_pose(jnp.asarray(v, dtype), jnp.asarray(z[n_a + n_local * slot[k]: n_a + n_local * (slot[k] + 1)], dtype),
                                     jnp.asarray(frame, dtype)))

    start_vertices = np.asarray(shape(jnp.asarray(a0, dtype)))
    masks = [np.asarray(o.mask, bool) for o in obs]
    if search_turns and times:
        z0 = _start_turns(z0, lambda z, k: placed(start_vertices, z, k), faces, [cameras[o.camera] for o in obs], masks, slot,
                          [n_a + n_local * j + 1 for j in range(len(times))])
    v0 = [placed(start_vertices, z0, k) for k in range(len(obs))]
    pairs = max(pair_capacity(tile_pairs(v, faces, cameras[o.camera], sigma=sigma, cull_backfaces=True), 1.5) for v, o in zip(v0, obs))
    plain = [Camera("view", cameras[o.camera].width, cameras[o.camera].height, cameras[o.camera].yfov, cameras[o.camera].pose,
                    cameras[o.camera].znear, cameras[o.camera].zfar, cameras[o.camera].principal_offset) for o in obs]
    parts = dict(
        space=_Start(jnp.asarray(z0, dtype)), basis=B, dirs=D, centre=c, frame=jnp.asarray(frame, dtype), change=jnp.asarray(change, dtype),
        penalty=jnp.asarray(np.sqrt(smoothness * degs * (degs + 1.0)), dtype), cameras=jax.tree.map(lambda *x: jnp.stack(x), *plain),
        slots=jnp.asarray(np.maximum(slot, 0)), is_ref=jnp.asarray(slot < 0), faces=jnp.asarray(faces),
        adjacency=jnp.asarray(edge_adjacency(faces)), scale=scale, n_local=n_local, n_slots=len(times), pairs=int(pairs),
        sigma=float(sigma))

    def build(rows, weights):
        return _SurfaceObjective(rows=jnp.asarray(rows), row_weight=jnp.asarray(weights, dtype), **parts)

    targets = jnp.asarray(np.stack([soft_target(m, sigma, o.coverage) for m, o in zip(masks, obs)]), dtype)
    z, steps = z0, 0
    for fitted_band in (band, None) if band is not None else (None,):
        rows, weights = _band_rows(masks, fitted_band)
        # Unscaled columns: scaled, the 8 x 6 benchmark's refinement took the same 14 steps. The normal
        # equations: ~190k rows and 146 columns on the pear's 8 x 6, where QR cost 1.8 s a step more, the
        # same surface to 15 digits (benchmarks/RESULTS.md).
        fit = solve(build(rows, weights), targets, method="lm", x0=z, max_steps=int(max_steps), rtol=TOLERANCE,
                    atol=TOLERANCE, scale_columns=False, normal_equations=True)
        z, result, steps = np.asarray(fit.x, np.float64), fit.result, steps + fit.num_steps
        if fitted_band is not None and _fitted_outside(build, masks, rows, weights, z, targets, dtype):
            break
    if not np.all(basis @ z[:n_a] > 0):
        raise WitherInputError("the refined surface folded through its centre (the masks disagree with the start: wrong cameras?)")
    fitted = trimesh.Trimesh(np.asarray(shape(jnp.asarray(z[:n_a], dtype)), np.float64), faces, process=False)
    mesh = fitted.copy()
    if floor_z is not None:
        mesh.vertices[:, 2] = np.maximum(mesh.vertices[:, 2], float(floor_z))
    locs = z[n_a:].reshape(-1, n_local)
    v1 = [placed(mesh.vertices, z, k) for k in range(len(obs))]
    poses = None if registration is None else Registration(times, tuple(tuple(float(x) for x in l[1:]) for l in locs),
                                                          axis=registration.axis, pivot=registration.pivot)
    cams = [cameras[o.camera] for o in obs]
    return RefinedSurface(mesh=mesh,
                          initial_volume_m3=float(trimesh.Trimesh(start_vertices, faces, process=False).volume),
                          volume_m3=float(mesh.volume), below_floor_m3=float(fitted.volume - mesh.volume),
                          registration=poses,
                          scales={t: float(np.exp(l[0])) for t, l in zip(times, locs)},
                          iou_before=_hard_iou(v0, faces, cams, masks), iou_after=_hard_iou(v1, faces, cams, masks),
                          converged=result == "successful", result=result, num_steps=int(steps), degree=int(degree),
                          band=None if fitted_band is None else float(fitted_band))
