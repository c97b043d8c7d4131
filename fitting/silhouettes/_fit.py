"""Fitting simulation parameters to silhouettes over time (masks from several cameras).

The residuals are `SilhouetteObjective`'s (`fitting.silhouettes._objective`); the options are
declared objects (`LossOptions`, `NuisanceOptions`, and `fitting.solvers`' `SolverOptions` and
`IntervalOptions`), as optimistix takes a solver object.

Solvers (`fitting.solvers.solve`): Levenberg-Marquardt / Gauss-Newton with a
forward-mode Jacobian (the rasteriser's plain-JAX path, ``autodiff="forward"``)
for a few scalars; BFGS on ``0.5 |r|^2`` with reverse mode (the rasteriser's
hand-written VJP) for the loss-multiplier field. Positive parameters are
fitted in log space (`fitting.ParameterSpace`). ``throw=False``; the result
code is reported as optimistix gives it.

Poses (``registration``, a `fitting.Registration`): the fruit at each listed
time is the simulated one turned about the vertical and moved (`fitting.silhouettes._registration`),
4 nuisances a time, for photos of a fruit put back on the board each day.

Uncertainty (scalar fits): Gauss-Newton ``(J^T J)^-1 sigma^2`` with
``sigma^2 = |r|^2 / (n_eff - p)`` (``p`` counting the image offsets) and ``n_eff`` the number of *informative*
pixels (soft prediction or mask within the boundary band), not all pixels:
pixels far inside or outside carry no information and would shrink the
interval. Neighbouring boundary pixels are correlated, so the interval is an
approximation; treat it as indicative. No interval is given for the
regularised loss-multiplier field (the prior dominates the poorly seen patches).
By default the intervals also carry the outline's model error (`_outline_error`: each time's
silhouettes' leftover dilation against their masks, as an error of every time's outline) and a
turn's the turn that changes its silhouettes as much (`_turn_misfit`); a turn that the
silhouettes do not see is reported as not identified (`IntervalOptions.outline_error`). What the
fit takes up leaves no residual, so an independent floor on each observation's outline error can
be given (`IntervalOptions.outline_floor_px`), and a rest mesh measured from the earliest time's
masks carries that time's error into every later prediction (`IntervalOptions.rest_from_first`).

Rows (``LossOptions.band``): every pixel, or those within ``band`` px of each mask's outline,
checked at the solution (the fit goes on with every pixel if one outside is not fitted exactly).
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax.numpy as jnp
import numpy as np
import wither_jax as wj
from wither_jax import WitherInputError

from ._camera import Camera
from ..parameters._parameters import ParameterSpace
from ..parameters._patches import SkinPatches, make_patches
from ..curves._report import FitReport, agg_subplots, parameter_intervals, solver_stats
from ..solvers._options import IntervalOptions, SolverOptions
from ..solvers._uncertainty import covariance, gauss_newton_uncertainty, standard_errors
from ._loss import mask_outline
from ._options import LossOptions, NuisanceOptions
from ._space import SilhouetteData, silhouette_data
from ._intervals import (TURN_IDENTIFIED_DEG, TURN_RIVAL_RATIO, _interval_meat, _masks_variance_inflation, _turn_identified,
                         _turn_misfit, turn_rivals)
from ._nuisance_report import _offset_report, _pose_report
from ._objective import SilhouetteObjective, _rows_at, _soft_all, jacobian_by_columns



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


# The loss-multiplier prior's default weight for silhouette fits of 128^2-pixel masks; other
# sizes scale it by 128^2 / pixels (`silhouette_smoothness`, `fit_silhouettes`).
SILHOUETTE_SMOOTHNESS = 1e-5
_SMOOTHNESS_PIXELS = 128 * 128


def silhouette_smoothness(cameras, observations) -> float:
    """The default loss-multiplier smoothness weight of a silhouette fit.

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
    start: dict | None = None,
    patches: SkinPatches | int | None = None,
    mass=None,
    loss: LossOptions = LossOptions(),
    nuisances: NuisanceOptions = NuisanceOptions(),
    solver: SolverOptions = SolverOptions(),
    intervals: IntervalOptions = IntervalOptions(),
) -> SilhouetteFit:
    """Fit parameters of a withering run to silhouettes over time.

    Arguments:
        model: the `wither_jax.Model` fitted (its file's coordinates are where the cameras see it).
        base_params: the run's `wither_jax.Params`: fix everything not fitted; the
            fitted parameters start from their values (or from ``start``).
        cameras: `Camera`s by name (a dict, or a list).
        observations: `fitting.Observation`s (``time_s``, ``camera``, ``mask``), e.g. from `load_manifest`.
        fit: parameter names (``"ks,diffusivity"``, ``("loss_multiplier",)``, ...; see `fitting.FIT_PARAMETERS`).
        start: optional {name: starting value} (CLI units).
        patches: `SkinPatches` or a patch count for ``loss_multiplier`` (default 32, drawn with ``solver.seed``).
        mass: an optional `fitting.CurveTarget` of scale readings (``mass_kg``) fitted with
            the masks. Each block is weighted by its noise: a first fit of the masks alone
            gives the silhouettes' residual noise sigma_s, and how much their correlated errors
            (the tiles' spread and the outline's model error, as in the intervals) widen what they
            say of the physics, a variance ratio c >= 1 (``stats["mass"]["masks_variance_inflation"]``);
            the readings' rows are then ``(sigma_s sqrt(c) / sigma_m) (a m(t) - y)`` with sigma_m the
            readings' own uncertainty (their CSV column, else ``loss.mass_sigma_kg``) and ``a`` the
            mesh-to-fruit mass ratio, eliminated as in `fitting.curves.CurveObjective`; the joint fit
            starts from the first one.
        loss: the `LossOptions` (the rasteriser's sharpness, the targets, the contour term,
            the loss-multiplier prior, the readings' noise).
        nuisances: the `NuisanceOptions` (image offsets, the registration's poses).
        solver: the `fitting.solvers.SolverOptions` (method, steps, starts, tolerances).
        intervals: the `fitting.solvers.IntervalOptions` (cluster-robust or Gauss-Newton).

    Returns:
        The `SilhouetteFit` (check ``report.converged`` and ``report.warnings``).

    Raises:
        WitherInputError: bad names, masks whose size differs from their camera's, unknown cameras, no observations.
    """
    for name, value, kind in (("loss", loss, LossOptions), ("nuisances", nuisances, NuisanceOptions),
                              ("solver", solver, SolverOptions), ("intervals", intervals, IntervalOptions)):
        if not isinstance(value, kind):
            raise WitherInputError(f"{name} must be a fitting.{kind.__module__.split('.')[1]}.{kind.__name__}, got {type(value).__name__}")
    sigma, contour_weight, target, smoothness = loss.sigma, loss.contour_weight, loss.target, loss.smoothness
    image_offset, registration = nuisances.image_offset, nuisances.registration
    method, max_steps, multistart, seed, rtol, atol = (solver.method, solver.max_steps, solver.multistart, solver.seed,
                                                       solver.rtol, solver.atol)
    interval_options, cluster_px = intervals, intervals.cluster_px
    intervals = intervals.kind
    from ..solvers._solve import pick_method, solve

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
    if registration is not None and registration.scale and mass is None:
        raise WitherInputError("a registration with scale=True frees each day's size, which is what the silhouettes measure "
                               "the physics by: it needs scale readings (mass=...)")
    if mass is not None and getattr(mass, "quantity", None) != "mass_kg":
        raise WitherInputError("mass must be a fitting.CurveTarget of mass (a curve with a mass column, e.g. time,mass_g)")
    if smoothness is None:
        smoothness = silhouette_smoothness(cameras, observations)
    names = tuple(n.strip() for n in fit.split(",")) if isinstance(fit, str) else tuple(fit)
    if "loss_multiplier" in names and not isinstance(patches, SkinPatches):
        patches = make_patches(model, 32 if patches is None else int(patches), seed=seed)
    space = ParameterSpace.create(names, base_params, patches if isinstance(patches, SkinPatches) else None, start)
    method = pick_method(method, space)
    autodiff = "reverse" if method == "bfgs" else "forward"
    dtype = base_params.dt.dtype
    objective = SilhouetteObjective.create(model, base_params, space, cameras, observations, sigma=sigma,
                                           contour_weight=contour_weight, smoothness=smoothness,
                                           cull_backfaces=loss.cull_backfaces, autodiff=autodiff, image_offset=image_offset,
                                           registration=registration)
    fspace = objective.space
    t0 = time.perf_counter()
    # The physics from its given values (0 in the solver's units), the offsets and poses from their start.
    x_start = np.concatenate([np.zeros(space.size), fspace.nuisance_start()])
    # With a band: its pixels first; if at that solution a pixel outside it is not fitted
    # exactly (the outline moved out of it), on with every pixel from there.
    for fitted_band in (loss.band, None) if loss.band is not None else (None,):
        data = silhouette_data(cameras, observations, dtype, sigma=sigma if target == "soft" else None, band=fitted_band)
        result = solve(objective, data, method=method, x0=x_start, max_steps=max_steps, multistart=multistart, seed=seed,
                       rtol=rtol, atol=atol, scale_columns=method != "bfgs")
        mass_stats = {"fitted": False}
        if mass is not None:
            # The silhouettes' noise and their correlated errors' weight from the masks-alone fit, then the joint
            # fit from there.
            r1, j1 = _solution_jacobian(objective, result, data, "loss_multiplier" in space.names)
            sil1 = [np.asarray(s, np.float64) for s in _soft_all(dataclasses.replace(objective, autodiff="forward"),
                                                                 jnp.asarray(result.x, dtype))]
            r1_data = r1[: len(r1) - objective.n_extra]
            sigma_s = math.sqrt(float(r1_data @ r1_data) / max(_informative_pixels(sil1, data) - fspace.size, 1))
            inflation = _masks_variance_inflation(objective, data, r1, j1, sil1, sigma_s, space.size, interval_options)
            sigma_m = (np.asarray(mass.sigma, np.float64) if mass.sigma is not None
                       else np.full(mass.n, 5e-4 if loss.mass_sigma_kg is None else float(loss.mass_sigma_kg)))
            data = dataclasses.replace(data, mass_times_s=jnp.asarray(mass.times_s, dtype), mass_kg=jnp.asarray(mass.values, dtype),
                                       mass_weights=jnp.asarray(sigma_s * math.sqrt(inflation or 1.0) / sigma_m, dtype))
            first = result
            x0 = np.array(first.x)
            if registration is not None and registration.scale:
                x0[: space.size] = 0.0  # the masks alone hardly measure the physics here: restart it from the given values
            result = solve(objective, data, method=method, x0=x0, max_steps=max_steps, seed=seed,
                           rtol=rtol, atol=atol, scale_columns=method != "bfgs")
            mass_stats = {"fitted": True, "n_readings": mass.n, "source": mass.source, "sigma_kg": sigma_m.tolist(),
                          "sigma_from": "the curve's uncertainty column" if mass.sigma is not None else "mass_sigma_kg",
                          "silhouette_noise": sigma_s, "masks_variance_inflation": inflation,
                          "masks_alone_steps": first.num_steps,
                          "masks_alone_values": dict(zip(space.labels(), np.asarray(space.values(jnp.asarray(first.x[: space.size], dtype)), np.float64).tolist())),
                          **({"masks_alone_note": "each later day's size was free: the masks alone hardly measure the physics, "
                              "the joint fit started the physics from the given values"} if registration is not None and registration.scale else {})}
        if fitted_band is None or _fitted_outside(objective, data, result.x):
            break
        x_start = np.asarray(result.x)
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
    # With the loss-multiplier field the prior's rows stay in J, so the covariance is the regularised
    # (posterior) one, and sigma^2 comes from the silhouettes' rows alone.
    r, jac = _solution_jacobian(objective, result, data, "loss_multiplier" in space.names)
    r_data = r[: len(r) - objective.n_extra] if "loss_multiplier" in space.names else r
    dof = n_eff - n_total
    sigma2 = float(r_data @ r_data) / dof if dof > 0 else float("nan")
    # Both covariances; the report's intervals use the one asked for.
    jtj = jac.T @ jac
    meat, n_clusters, robust, stat_meat, outline = _interval_meat(objective, data, sil, r, jac, jtj, sigma2, interval_options)
    if intervals == "cluster" and not robust:
        warnings.append(f"only {n_clusters} informative {cluster_px}-px tiles for {n_total} parameters: Gauss-Newton intervals "
                        "(outline pixels counted as independent; likely too narrow)")
    cond, identifiable, se, corr = gauss_newton_uncertainty(
        jac, sigma2, labels, "the silhouettes", warnings,
        meat=(stat_meat + outline["meat"]) if outline is not None else (meat if robust else None), jtj=jtj)
    se_gn, se_cluster = (standard_errors(covariance(jtj, sigma2, m)) for m in (None, meat))
    se_outline = standard_errors(covariance(jtj, sigma2, outline["meat"])) if outline is not None else np.zeros_like(se)
    se_outline_res = standard_errors(covariance(jtj, sigma2, outline["meat_residuals"])) if outline is not None else np.zeros_like(se)
    turns = _turn_misfit(fspace, jac, outline) if outline is not None else {}
    rivals = {}  # filled wherever `turns` is
    if turns:
        rivals = turn_rivals(fwd, x, data, fspace)
        se = se.copy()
        for j, (dtheta, _) in turns.items():
            se[j] = math.hypot(se[j], dtheta)
        loose = [f"day {fspace.registration.times_s[n] / 86400:g}" for n, j in enumerate(sorted(turns))
                 if not _turn_identified(turns[j], se[j], outline["delta"], rivals[j])]
        if loose:
            warnings.append(f"turns not identified ({', '.join(loose)}): turned by {TURN_IDENTIFIED_DEG:g} deg the fruit's outline "
                            f"moves on average by less than the outline's model error ({outline['delta']:.3g} px), the turn's "
                            f"interval is wider than +-{TURN_IDENTIFIED_DEG:g} deg, or another turn fits its photos within "
                            f"{TURN_RIVAL_RATIO:g}x its misfit (stats.poses): a near-symmetric fruit's turn is "
                            "not measured by its silhouettes; their ci95 is every turn")
    # The physics' intervals from the full covariance (offsets marginalised).
    phys_result = dataclasses.replace(result, x=np.asarray(result.x)[:p])
    values, ci = parameter_intervals(space, x[:p], phys_result, se[:p], identifiable, warnings)
    offsets, offset_stats = _offset_report(fspace, np.asarray(result.x, np.float64), se, corr)
    poses, pose_stats = _pose_report(fspace, np.asarray(result.x, np.float64), se, turns,
                                     outline["delta"] if outline is not None else 0.0, rivals)
    if "loss_multiplier" in space.names:
        warnings.append("loss_multiplier intervals leave out the fit mesh's own error: they do not cover the mesh-to-mesh "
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
        "band_px": None if data.rows is None else float(loss.band),
        "band_fell_back": loss.band is not None and data.rows is None,
        "n_rows": int(sum(int(np.asarray(m).size) for m in data.masks) if data.rows is None
                      else sum(int(r.shape[0]) for r in data.rows)),
        "n_informative_pixels": n_eff,
        "target": target,
        "intervals": "cluster" if robust else "gauss-newton",
        "cluster_px": cluster_px,
        "n_clusters": n_clusters,
        "stderr_gauss_newton": se_gn[:p].tolist(),
        "stderr_cluster_robust": se_cluster[:p].tolist(),
        "stderr_outline_error": se_outline[:p].tolist(),
        "stderr_outline_error_residuals": se_outline_res[:p].tolist(),
        "outline_error": None if outline is None else {
            "rms_px": outline["rms_px"], "by_time_px": outline["by_time_px"], "floor_px": outline["floor_px"],
            "delta_px": outline["delta"], "delta_by_time_px": outline["delta_by_time_px"], "rest_from_first": outline["rest_from_first"],
            "note": "each time's silhouettes as dilated (+) or eroded (-) against their masks, px: the residuals' "
                    "projection on a uniform move of the whole outline; their RMS (rms_px), or floor_px over the root of the "
                    "time's photos where larger (delta_by_time_px; delta_px their RMS), as an error of every time's outline, is in the intervals (stderr_outline_error; the "
                    "reported stderr and ci95 combine it with the intervals' kind); rest_from_first: the earliest "
                    "time's error counted as moving every later time's predicted outline (the rest mesh measured from it)"},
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


def _solution_jacobian(objective, result, data: SilhouetteData, by_columns: bool):
    """The residuals and forward-mode Jacobian at ``result.x`` (float64 NumPy): one tangent at a time
    where there are many columns (``by_columns``: the loss-multiplier field), else the solver's own
    evaluation at its last accepted step, or the same compiled program once more."""
    fwd = dataclasses.replace(objective, autodiff="forward")
    x = jnp.asarray(result.x, data.weights.dtype)
    if by_columns:
        r, jac = jacobian_by_columns(fwd, x, data)
    elif result.evaluation is not None:
        r, jac = result.evaluation["residuals"], result.evaluation["jac"]
    else:
        from ..solvers._solve import residuals_and_jacobian

        r, jac = residuals_and_jacobian(fwd, x, data)
    return np.asarray(r, np.float64), np.asarray(jac, np.float64)


def _fitted_outside(objective, data: SilhouetteData, x) -> bool:
    """Whether at ``x`` every pixel outside ``data.rows`` has exactly zero residual (the soft
    silhouette saturated and equal to its target there): then ``x`` is a solution of the
    fit on every pixel too."""
    fwd = dataclasses.replace(objective, autodiff="forward")
    sil = _soft_all(fwd, jnp.asarray(x, data.weights.dtype))
    for i, (s, m) in enumerate(zip(sil, data.masks)):
        outside = np.ones(np.asarray(m).size, bool)
        outside[np.asarray(data.rows[i])] = False
        diff = (np.asarray(s) - np.asarray(m)).reshape(-1)[outside]
        if objective.contour_weight > 0:
            diff = np.concatenate([diff, (np.asarray(s) * np.asarray(data.dist[i])).reshape(-1)[outside]])
        if np.any(diff != 0):
            return False
    return True


def _informative_pixels(silhouettes, data: SilhouetteData) -> int:
    """Pixels that carry information: the soft prediction or the mask's outline within the boundary band."""
    n = 0
    for s, m in zip(silhouettes, data.masks):
        s = np.asarray(s)
        n += int((((s > 0.01) & (s < 0.99)) | mask_outline(np.asarray(m) > 0.5)).sum())
    return n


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
