"""One call from a target curve to a `FitReport`: space, objective, solve, analyse."""

from __future__ import annotations

import wither_jax as wj
from wither_jax import WitherInputError

from ._objective import CurveObjective, curve_data
from ._options import CurveOptions
from ..parameters._parameters import ParameterSpace
from ..parameters._patches import SkinPatches, make_patches
from ..solvers._options import SolverOptions
from ._report import FitReport, analyse
from ._targets import CurveTarget


def fit_curve(
    model: wj.Model,
    params: wj.Params,
    target: CurveTarget,
    names,
    *,
    start: dict | None = None,
    patches: SkinPatches | int | None = None,
    curve: CurveOptions = CurveOptions(),
    solver: SolverOptions = SolverOptions(max_steps=100),
) -> FitReport:
    """Fit parameters of a withering run to a mass or volume curve.

    Arguments:
        model: the `wither_jax.Model` to simulate (need not be the mesh the target came from).
        params: the run's `wither_jax.Params`: fixes everything not fitted, and
            its values of the fitted parameters are the start.
        target: the `CurveTarget`.
        names: parameter names (``"ks,diffusivity"`` or a list; see `FIT_PARAMETERS`).
        start: optional {name: starting value}, CLI units.
        patches: `SkinPatches` or a patch count for ``loss_multiplier`` (default 32, drawn with ``solver.seed``).
        curve: the `CurveOptions` (rows recorded, the size ratio eliminated, the loss-multiplier regulariser).
        solver: the `fitting.solvers.SolverOptions` (method, step limit per start, extra
            Latin-hypercube starts and their seed, tolerances); by default 100 steps, twice `SolverOptions`'.

    Returns:
        The `FitReport` (check ``converged`` and ``warnings``).

    Raises:
        WitherInputError: options of the wrong type, bad names or starts.
    """
    from ..solvers._solve import solve

    for name, value, kind in (("curve", curve, CurveOptions), ("solver", solver, SolverOptions)):
        if not isinstance(value, kind):
            raise WitherInputError(f"{name} must be a fitting {kind.__name__}, got {type(value).__name__}")
    names = tuple(names.split(",")) if isinstance(names, str) else tuple(names)
    if "loss_multiplier" in names and not isinstance(patches, SkinPatches):
        patches = make_patches(model, 32 if patches is None else int(patches), seed=solver.seed)
    space = ParameterSpace.create(names, params, patches if isinstance(patches, SkinPatches) else None, start)
    objective = CurveObjective.create(model, params, target, space, save_every=curve.save_every, fit_scale=curve.fit_scale,
                                      smoothness=curve.smoothness)
    data = curve_data(target, params.dt.dtype)
    result = solve(objective, data, method=solver.method, max_steps=solver.max_steps, multistart=solver.multistart,
                   seed=solver.seed, rtol=solver.rtol, atol=solver.atol)
    return analyse(objective, data, result)
