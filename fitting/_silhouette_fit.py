"""Fitting simulation parameters to silhouettes over time (masks from several cameras).

One `wither_jax.rollout` with ``save_fields=True`` reaches the last observation
time; the skin at each observation time is the linear interpolation between
the two recorded rows around it (static weights: the times need not be
multiples of ``dt``). Each (camera, time) pair is soft-rasterised
(`fitting.soft_silhouette`) and compared with its mask.

Residuals (least squares, ``0.5 |r|^2`` is minimised):

* per pixel, ``(S(p) - M(p)) / sqrt(area_i)`` with ``S`` the soft silhouette,
  ``M`` the mask and ``area_i`` the mask's pixel count, so every observation
  weighs the same whatever its size. At a perfect match of a hard mask this is
  a smooth surrogate of ``1 - IoU`` (which is reported per observation);
* optionally (``contour_weight > 0``) ``sqrt(contour_weight) * S(p) * dist(p)``
  with ``dist`` the distance to the mask (`boundary_distance_map`): a pull
  towards a target that the prediction does not overlap;
* for ``loss_field``, the patch smoothness residuals of
  `fitting.smoothness_residuals`.

Solvers (`fitting.solve`): Levenberg-Marquardt / Gauss-Newton with a
forward-mode Jacobian (the rasteriser's plain-JAX path, ``autodiff="forward"``)
for a few scalars; BFGS on ``0.5 |r|^2`` with reverse mode (the rasteriser's
hand-written VJP) for the loss-multiplier field. Positive parameters are
fitted in log space (`fitting.ParameterSpace`). ``throw=False``; the result
code is reported as optimistix gives it.

Uncertainty (scalar fits): Gauss-Newton ``(J^T J)^-1 sigma^2`` with
``sigma^2 = |r|^2 / (n_eff - p)`` and ``n_eff`` the number of *informative*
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
from ._parameters import ParameterSpace
from ._patches import SkinPatches, make_patches, smoothness_residuals
from ._raster import edge_adjacency, soft_silhouette, tile_pairs
from ._report import FitReport, agg_subplots, parameter_intervals, solver_stats
from ._uncertainty import cluster_meat, covariance, gauss_newton_uncertainty, standard_errors
from ._silhouette_loss import boundary_distance_map, soft_target


class SilhouetteData(eqx.Module):
    """Observed masks as arrays (one entry per observation; sizes may differ per camera).

    Attributes:
        masks: per observation, (H, W) target in [0, 1] (the mask, or its `soft_target`;
            above 1/2 exactly on the mask either way).
        dist: per observation, (H, W) distance to the mask / image diagonal.
        weights: (n_obs,) ``1 / sqrt(mask area)``.
        times_s: (n_obs,) observation times.
    """

    masks: tuple
    dist: tuple
    weights: Float[Array, " n"]
    times_s: Float[Array, " n"]


class SilhouetteObjective(eqx.Module):
    """Residuals of a silhouette fit as a function of the solver's vector ``x``.

    Build with `SilhouetteObjective.create`. Also offers ``predict``,
    ``scale`` and ``fitted_rows`` (the volume at the observation times) so
    that `fitting.solve` / `fitting.evaluate` can scale its columns.
    """

    space: ParameterSpace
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

    @property
    def n_extra(self) -> int:
        if self.smoothness > 0 and self.space.patches is not None and "loss_field" in self.space.names:
            return int(self.space.patches.adjacency.shape[0])
        return 0

    @property
    def n_nuisance(self) -> int:
        return 0

    def _curve(self, x):
        params = self.space.apply(self.params, x)
        _, curve = wj.rollout(self.model, params, self.state0, self.n_steps, 1, save_fields=True)
        return curve

    def positions_at(self, curve, i: int):
        lo, hi, w = self.rows[i]
        return curve.positions[lo] if w == 0.0 else (1.0 - w) * curve.positions[lo] + w * curve.positions[hi]

    def silhouettes(self, x) -> list:
        """Soft silhouettes at ``x``, one per observation."""
        curve = self._curve(x)
        out = []
        for i, c in enumerate(self.cam_index):
            out.append(soft_silhouette(self.positions_at(curve, i), self.faces, self.cameras[c], sigma=self.sigma,
                                       max_pairs=self.max_pairs[c], cull_backfaces=self.cull_backfaces,
                                       autodiff=self.autodiff, aggregate=self.aggregate, adjacency=self.adjacency))
        return out

    def residuals(self, x: Float[Array, " p"], data: SilhouetteData) -> Float[Array, " m"]:
        """Per-pixel residuals of every observation (then contour and regulariser rows)."""
        sil = self.silhouettes(x)
        parts = [data.weights[i] * (s - data.masks[i]).reshape(-1) for i, s in enumerate(sil)]
        if self.contour_weight > 0:
            cw = math.sqrt(self.contour_weight)
            parts += [cw * (s * data.dist[i]).reshape(-1) for i, s in enumerate(sil)]
        if self.n_extra:
            sl = self.space.slices()["loss_field"]
            parts.append(smoothness_residuals(self.space.patches, x[sl], self.smoothness))
        return jnp.concatenate(parts)

    def row_clusters(self, data: SilhouetteData, tile: int) -> np.ndarray:
        """Cluster id of every residual row: its camera and ``tile`` x ``tile`` pixel
        tile, pooled over times (the same stretch of outline seen again); the prior's
        rows get -1. For `fitting._uncertainty.cluster_meat`."""
        n_tiles = [-(-cam.height // tile) * -(-cam.width // tile) for cam in self.cameras]
        first = np.concatenate([[0], np.cumsum(n_tiles)])  # each camera's own range of ids
        per_obs = []
        for c in self.cam_index:
            h, w = self.cameras[c].height, self.cameras[c].width
            ty, tx = np.arange(h)[:, None] // tile, np.arange(w)[None, :] // tile
            per_obs.append((first[c] + ty * -(-w // tile) + tx).reshape(-1))
        parts = per_obs * (2 if self.contour_weight > 0 else 1)
        return np.concatenate(parts + [np.full(self.n_extra, -1)])

    # --- what `fitting.evaluate` expects (a volume curve, for reports and column scaling)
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
               smoothness=1.0, cull_backfaces=True, autodiff="forward", pair_margin=1.5, aggregate="contour"):
        """The objective of fitting ``space`` to ``observations`` seen by ``cameras``."""
        dt = float(params.dt)
        t_max = max(o.time_s for o in observations)
        n_steps = max(1, math.ceil(t_max / dt - 1e-9))
        rows = []
        for o in observations:
            f = o.time_s / dt
            lo = min(int(math.floor(f + 1e-9)), n_steps)
            w = f - lo
            w = 0.0 if abs(w) < 1e-9 else float(w)
            rows.append((lo, min(lo + 1, n_steps), w))
        names = list(cameras)
        cam_index = tuple(names.index(o.camera) for o in observations)
        faces = jnp.asarray(model.boundary_faces, jnp.int32)
        rest = jnp.asarray(model.rest_nodes, params.dt.dtype)
        max_pairs = []
        for n in names:
            k = tile_pairs(rest, faces, cameras[n], sigma=sigma, cull_backfaces=cull_backfaces)
            max_pairs.append(int(-(-int(k * pair_margin + 64) // 256) * 256))
        return cls(space=space, params=params, model=model, state0=wj.init_state(model, params), cameras=tuple(cameras[n] for n in names),
                   faces=faces, adjacency=jnp.asarray(edge_adjacency(model.boundary_faces)), n_steps=n_steps, rows=tuple(rows), cam_index=cam_index, max_pairs=tuple(max_pairs),
                   sigma=float(sigma), contour_weight=float(contour_weight),
                   smoothness=float(smoothness) if "loss_field" in space.names else 0.0,
                   cull_backfaces=bool(cull_backfaces), autodiff=autodiff, aggregate=aggregate)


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
        if not m.any():
            raise WitherInputError(f"observation {i} (camera {o.camera!r}, t = {o.time_s:g} s): the mask is empty")
        masks.append(jnp.asarray(m if sigma is None else soft_target(m, sigma), dtype))
        dist.append(jnp.asarray(boundary_distance_map(m), dtype))
        w.append(1.0 / math.sqrt(m.sum()))
    return SilhouetteData(masks=tuple(masks), dist=tuple(dist), weights=jnp.asarray(w, dtype),
                          times_s=jnp.asarray([o.time_s for o in observations], dtype))


@eqx.filter_jit
def _soft_all(objective, x):
    return objective.silhouettes(x)


@eqx.filter_jit
def _jac(objective, x, data):
    f = lambda z: objective.residuals(z, data)  # noqa: E731
    return f(x), jax.jacfwd(f)(x)


@eqx.filter_jit
def _jvp_column(objective, x, data, tangent):
    return jax.jvp(lambda z: objective.residuals(z, data), (x,), (tangent,))


def jacobian_by_columns(objective, x, data):
    """Residuals and forward-mode Jacobian, one tangent (column) at a time.

    The same matrix as ``jax.jacfwd`` at the memory of one tangent: for the 32
    patches of a loss field, ``jacfwd`` carries 32 tangents of every pixel's
    rasteriser state at once.

    Arguments:
        objective: a `SilhouetteObjective` with ``autodiff="forward"``.
        x: (p,) solver coordinates.
        data: its `SilhouetteData`.

    Returns:
        ``(r, J)``: (m,) residuals and the (m, p) Jacobian, NumPy float64.
    """
    eye = jnp.eye(x.shape[0], dtype=x.dtype)
    pairs = [_jvp_column(objective, x, data, eye[k]) for k in range(x.shape[0])]
    r = np.asarray(pairs[0][0], np.float64)  # every jvp's primal output is the residual vector
    return r, np.stack([np.asarray(t, np.float64) for _, t in pairs], axis=1)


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
    """

    report: FitReport
    objective: SilhouetteObjective
    data: SilhouetteData
    silhouettes: list
    iou: list
    curve: dict
    observations: list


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
            ``cluster_px``-square pixel tiles over all times (`fitting._uncertainty`);
            ``"gauss-newton"``: every informative pixel independent (narrower).
            Both standard errors are in ``report.stats``.
        cluster_px: tile size of the clusters, pixels.
        target: ``"soft"`` (default): each mask drawn with the rasteriser's own
            blur profile (`fitting.soft_target`), so the truth's silhouette fits it
            and the blur adds no curvature-dependent bias; ``"binary"``: the masks as
            they are (on a pear the blur alone moved D by -8 % and Ks by +1 %).

    Returns:
        The `SilhouetteFit` (check ``report.converged`` and ``report.warnings``).

    Raises:
        WitherInputError: bad names, masks whose size differs from their camera's, unknown cameras, no observations.
    """
    from ._solve import pick_method, solve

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
                                           cull_backfaces=cull_backfaces, autodiff=autodiff)
    t0 = time.perf_counter()
    result = solve(objective, data, method=method, max_steps=max_steps, multistart=multistart, seed=seed,
                   rtol=rtol, atol=atol, scale_columns=method != "bfgs")
    x = jnp.asarray(result.x, dtype)
    fwd = dataclasses.replace(objective, autodiff="forward")
    sil = [np.asarray(s, np.float64) for s in _soft_all(fwd, x)]
    iou = []
    n_eff = 0
    for s, m in zip(sil, data.masks):
        m = np.asarray(m) > 0.5
        h = s > 0.5
        iou.append(float((h & m).sum() / max((h | m).sum(), 1)))
        band = (s > 0.01) & (s < 0.99)
        from scipy import ndimage

        edge = m ^ ndimage.binary_erosion(m)
        n_eff += int((band | edge).sum())
    warnings = []
    p = space.size
    labels = space.labels()
    if "loss_field" in space.names:
        # Many columns: one tangent at a time. The prior's rows stay in J, so the
        # covariance is the regularised (posterior) one, and sigma^2 comes from
        # the silhouettes' rows alone.
        r, jac = jacobian_by_columns(fwd, x, data)
        n_prior = objective.n_extra
        r_data = r[: len(r) - n_prior]
    else:
        r, jac = (np.asarray(a, np.float64) for a in _jac(fwd, x, data))
        r_data = r
    dof = n_eff - p
    sigma2 = float(r_data @ r_data) / dof if dof > 0 else float("nan")
    # Both covariances; the report's intervals use the one asked for.
    meat, n_clusters = cluster_meat(jac, r, objective.row_clusters(data, cluster_px))
    robust = intervals == "cluster" and n_clusters >= 2 * p
    if intervals == "cluster" and not robust:
        warnings.append(f"only {n_clusters} informative {cluster_px}-px tiles for {p} parameters: Gauss-Newton intervals "
                        "(outline pixels counted as independent; likely too narrow)")
    jtj = jac.T @ jac
    cond, identifiable, se, corr = gauss_newton_uncertainty(jac, sigma2, labels, "the silhouettes", warnings,
                                                            meat=meat if robust else None, jtj=jtj)
    se_gn, se_cluster = (standard_errors(covariance(jtj, sigma2, m)) for m in (None, meat))
    values, ci = parameter_intervals(space, x, result, se, identifiable, warnings)
    if "loss_field" in space.names:
        warnings.append("loss_field intervals leave out the fit mesh's own error: across meshes a planted cut's "
                        "multiplier fell outside them (benchmarks/RESULTS.md)")
    if "diffusivity" in space.names:
        warnings.append("the diffusivity interval leaves out the fit mesh's own error: on the benchmark pear D moved "
                        "the outline so little (+12 % D: 0.2-0.3 % of its area over 40 days) that fit meshes of the "
                        "masks' own surface with coarser tets read it 0-8 % low and one sampling the skin more "
                        "coarsely ~12 % low (benchmarks/RESULTS.md)")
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
        "stderr_gauss_newton": se_gn.tolist(),
        "stderr_cluster_robust": se_cluster.tolist(),
        "n_params": p,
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
                         curve={"time_s": t_rows, "volume_m3": v_rows, "mass_kg": m_rows}, observations=observations)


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
