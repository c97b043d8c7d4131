"""One call from a target curve to a `FitReport`: space, objective, solve, analyse."""

from __future__ import annotations

import wither_jax as wj

from ._objective import CurveObjective, curve_data
from ..parameters._parameters import ParameterSpace
from ..parameters._patches import SkinPatches, make_patches
from ._report import FitReport, analyse
from ._targets import CurveTarget


def fit_curve(
    model: wj.Model,
    params: wj.Params,
    target: CurveTarget,
    names,
    *,
    method: str = "auto",
    max_steps: int = 100,
    multistart: int = 0,
    seed: int = 0,
    start: dict | None = None,
    patches: SkinPatches | int | None = None,
    smoothness: float = 1.0,
    save_every: int = 1,
    fit_scale: bool = True,
    rtol: float | None = None,
    atol: float | None = None,
) -> FitReport:
    """Fit parameters of a withering run to a mass or volume curve.

    Arguments:
        model: the `wither_jax.Model` to simulate (need not be the mesh the target came from).
        params: the run's `wither_jax.Params`: fixes everything not fitted, and
            its values of the fitted parameters are the start.
        target: the `CurveTarget`.
        names: parameter names (``"ks,diffusivity"`` or a list; see `FIT_PARAMETERS`).
        method: ``"auto"``, ``"lm"``, ``"gauss-newton"`` or ``"bfgs"`` (see `solve`).
        max_steps: solver step limit per start.
        multistart: extra Latin-hypercube starts.
        seed: seed of the hypercube and of the skin patches.
        start: optional {name: starting value}, CLI units.
        patches: `SkinPatches` or a patch count for ``loss_multiplier`` (default 32).
        smoothness: loss-multiplier regulariser weight.
        save_every: steps between recorded rows of the rollout.
        fit_scale: eliminate the mesh-to-fruit size ratio (see `CurveObjective`).
        rtol, atol: solver tolerances (default by dtype).

    Returns:
        The `FitReport` (check ``converged`` and ``warnings``).
    """
    from ..solvers._solve import solve

    names = tuple(names.split(",")) if isinstance(names, str) else tuple(names)
    if "loss_multiplier" in names and not isinstance(patches, SkinPatches):
        patches = make_patches(model, 32 if patches is None else int(patches), seed=seed)
    space = ParameterSpace.create(names, params, patches if isinstance(patches, SkinPatches) else None, start)
    objective = CurveObjective.create(model, params, target, space, save_every=save_every, fit_scale=fit_scale, smoothness=smoothness)
    data = curve_data(target, params.dt.dtype)
    result = solve(objective, data, method=method, max_steps=max_steps, multistart=multistart, seed=seed, rtol=rtol, atol=atol)
    return analyse(objective, data, result)
