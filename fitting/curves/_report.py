"""What a fit found and how sure it is: values, 95 % intervals, correlations, plots, fit.json.

Uncertainty is the Gauss-Newton (Laplace) approximation at the solution:
``Cov(x) = (J^T J)^-1 sigma^2``, with ``J`` the Jacobian of the weighted
residuals in the solver's coordinates (log of positive parameters).
``sigma^2 = |r|^2 / (n - p)`` (``p`` counting the eliminated scale) when the
target has no uncertainties; with uncertainties the residuals are already
whitened and ``sigma^2 = 1`` (the reduced chi-square is reported beside it).
Intervals are ``x +- 1.96 se`` mapped to values: multiplicative for log
parameters, additive otherwise. ``J^T J`` with a condition number above
`CONDITION_LIMIT` (or a zero column) triggers an identifiability warning
(`fitting.solvers._uncertainty`, which also holds the silhouettes' cluster-robust form).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np
import wither_jax as wj

from ..parameters._parameters import FIT_PARAMETERS
from ._targets import TIME_UNITS
from ..solvers._uncertainty import Z95, gauss_newton_uncertainty



@dataclasses.dataclass
class FitReport:
    """A fit's outcome.

    Attributes:
        names: fitted parameter names.
        labels: one label per component of ``x``.
        x: (p,) solver vector at the end.
        values: {name: value} in the parameters' units (a list for ``loss_multiplier``).
        ci95: {name: [lo, hi]} (a list of pairs for ``loss_multiplier``).
        stderr_x: (p,) standard errors in the solver's coordinates.
        correlation: (p, p) correlation matrix.
        condition_number: of J^T J.
        identifiable: False when J^T J is near singular.
        warnings: human-readable warnings (identifiability, bounds, convergence).
        converged: the solver's verdict.
        stats: solver and residual statistics (steps, result, wall time, sigma, ...).
        fitted_times_s, fitted_values: the simulated curve at the fit (target scale).
        residuals: (n,) weighted residuals at the target times.
        predicted: (n,) fitted values at the target times.
    """

    names: list
    labels: list
    x: np.ndarray
    values: dict
    ci95: dict
    stderr_x: np.ndarray
    correlation: np.ndarray
    condition_number: float
    identifiable: bool
    warnings: list
    converged: bool
    stats: dict
    fitted_times_s: np.ndarray
    fitted_values: np.ndarray
    residuals: np.ndarray
    predicted: np.ndarray


def parameter_intervals(space, x, result, se, identifiable: bool, warnings: list[str]):
    """Values and 95 % intervals in the user's units (log-space parameters: multiplicative).

    Arguments:
        space: the `ParameterSpace`.
        x: the solution in the solver's coordinates.
        result: the `SolveResult` (for bounds and convergence warnings).
        se: standard errors in the solver's coordinates.
        identifiable: from `gauss_newton_uncertainty`.
        warnings: list the warnings are appended to.

    Returns:
        ``(values, ci95)``: dicts by parameter name (lists for ``loss_multiplier``).
    """
    values_x = np.asarray(space.values(np.asarray(x)), np.float64)
    log, typ = space.is_log(), space.typical()
    with np.errstate(over="ignore", invalid="ignore"):
        lo = np.where(log, values_x * np.exp(-Z95 * se), values_x - Z95 * typ * se)
        hi = np.where(log, values_x * np.exp(Z95 * se), values_x + Z95 * typ * se)
    loose = [lab for lab, s_, lg in zip(space.labels(), se, log) if lg and identifiable and s_ > 1.0]
    if loose:
        warnings.append(f"poorly determined: {', '.join(loose)} (the 95 % interval spans more than a factor 50)")
    values, ci = {}, {}
    for name, sl in space.slices().items():
        if name == "loss_multiplier":
            values[name] = values_x[sl].tolist()
            ci[name] = [[float(a), float(b)] for a, b in zip(lo[sl], hi[sl])]
        else:
            values[name] = float(values_x[sl][0])
            ci[name] = [float(lo[sl][0]), float(hi[sl][0])]
    bounds = space.at_bounds(result.x)
    if bounds:
        warnings.append(f"at a bound: {', '.join(bounds)} (the interval ignores the bound)")
    if not result.converged:
        warnings.append(f"not converged: {result.result} after {result.num_steps} steps (max {result.max_steps})")
    return values, ci


def solver_stats(result) -> dict:
    """What every fit report says about its solve: solver, result code, steps, wall time."""
    return {"solver": result.method, "result": result.result, "num_steps": result.num_steps, "max_steps": result.max_steps, "wall_s": result.wall_s,
            "n_starts": len(result.starts), "starts": result.starts}


def analyse(objective, data, result, *, jac_mode: str | None = None) -> FitReport:
    """Uncertainty, correlations and warnings of a solved fit.

    Arguments:
        objective: the `CurveObjective` that was solved.
        data: its `CurveData`.
        result: the `SolveResult`.
        jac_mode: ``"fwd"`` or ``"rev"`` for the final Jacobian (default: forward
            mode unless there are more parameters than residuals).

    Returns:
        The `FitReport`.
    """
    import jax.numpy as jnp

    from ..solvers._solve import evaluate

    space = objective.space
    x = jnp.asarray(result.x, space.start.dtype)
    n = int(data.values.shape[0])
    p = space.size
    mode = jac_mode or ("fwd" if p <= n else "rev")
    kept = result.evaluation if (mode == "fwd" and hasattr(objective, "outputs")) else None  # with evaluate's extras
    ev = kept if kept is not None else evaluate(objective, x, data, mode)
    r, jac = np.asarray(ev["residuals"], np.float64), np.asarray(ev["jac"], np.float64)
    r_data = r[:n]
    dof = n - p - objective.n_nuisance
    ssr = float(r_data @ r_data)
    if data.has_sigma:
        sigma2 = 1.0
    else:
        sigma2 = ssr / dof if dof > 0 else float("nan")
    warnings = []
    cond, identifiable, se, corr = gauss_newton_uncertainty(jac, sigma2, space.labels(), "the curve", warnings)
    values, ci = parameter_intervals(space, x, result, se, identifiable, warnings)
    pred, scale, t_rows, v_rows = np.asarray(ev["predicted"], np.float64), float(ev["scale"]), ev["row_times"], ev["row_values"]
    stats = {
        **solver_stats(result),
        "n_points": n,
        "n_params": p,
        "n_nuisance": objective.n_nuisance,
        "dof": dof,
        "ssr": ssr,
        "sigma2": sigma2,
        "reduced_chi2": ssr / dof if dof > 0 else None,
        "rms_relative_residual": float(np.sqrt(np.mean(((scale * pred - np.asarray(data.values)) / np.asarray(data.values)) ** 2))),
        "scale": scale,
        "condition_number": cond,
        "identifiable": identifiable,
        "n_steps_simulated": objective.simulator.n_steps,
        "save_every": objective.simulator.save_every,
        "dtype": str(space.start.dtype),
    }
    if dof <= 0:
        warnings.append(f"{n} points cannot give an uncertainty for {p + objective.n_nuisance} parameters (need more points)")
    return FitReport(names=list(space.names), labels=space.labels(), x=np.asarray(result.x), values=values, ci95=ci,
                     stderr_x=se, correlation=corr, condition_number=cond, identifiable=identifiable, warnings=warnings,
                     converged=bool(result.converged), stats=stats, fitted_times_s=np.asarray(t_rows, np.float64),
                     fitted_values=np.asarray(v_rows, np.float64), residuals=r_data, predicted=scale * pred)


def versions() -> dict:
    """Versions of Python and the packages a fit depends on."""
    return wj.package_versions(("wither-jax", "jax", "jaxlib", "equinox", "optimistix", "numpy", "scipy"))


def _clean(v):
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_clean(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def fit_json(report: FitReport, extra: dict | None = None) -> dict:
    """The ``fit.json`` content: params (value, ci95, unit), converged, correlation, stats, warnings, versions."""
    params = {n: {"value": report.values[n], "ci95": report.ci95[n], "unit": FIT_PARAMETERS[n].unit} for n in report.names}
    out = {
        "params": params,
        "converged": report.converged,
        "correlation": {"labels": report.labels, "matrix": report.correlation},
        "stats": report.stats,
        "warnings": report.warnings,
        "versions": versions(),
    }
    if extra:
        out.update(extra)
    return _clean(out)


def write_fit_json(path: str | os.PathLike, report: FitReport, extra: dict | None = None) -> None:
    """Write ``fit.json`` atomically (a temporary file, then a rename)."""
    wj.atomic_write(path, json.dumps(fit_json(report, extra), indent=2, allow_nan=False) + "\n")


def _write_table(path: str | os.PathLike, header: str, *columns) -> None:
    """Equal-length columns of numbers as CSV under ``header``, atomically; each value the shortest
    text that reads back to the same float64 (Python floats: the repr of a NumPy scalar would
    write ``np.float64(...)``)."""
    rows = zip(*(np.asarray(c, np.float64).tolist() for c in columns))
    wj.atomic_write(path, "\n".join([header] + [",".join(map(repr, row)) for row in rows]) + "\n")


def write_fitted_curve(path: str | os.PathLike, report: FitReport, target) -> None:
    """The simulated curve at the fit (``time_days`` and the target's value unit) as CSV."""
    col, to_unit = target.value_unit
    _write_table(path, f"time_days,{col}", np.asarray(report.fitted_times_s) / TIME_UNITS["time_days"],
                 np.asarray(report.fitted_values) * to_unit)


def write_residuals(path: str | os.PathLike, report: FitReport, target) -> None:
    """Target, fit and weighted residual at every target time, as CSV."""
    col, to_unit = target.value_unit
    _write_table(path, f"time_days,target_{col},fitted_{col},weighted_residual",
                 np.asarray(target.times_s) / TIME_UNITS["time_days"], np.asarray(target.values) * to_unit,
                 np.asarray(report.predicted) * to_unit, report.residuals)


def write_silhouette_curve(path: str | os.PathLike, curve: dict) -> None:
    """A silhouette fit's simulated curve (``SilhouetteFit.curve``) as CSV: ``time_days,volume_m3,mass_kg``."""
    _write_table(path, "time_days,volume_m3,mass_kg", np.asarray(curve["time_s"]) / TIME_UNITS["time_days"],
                 curve["volume_m3"], curve["mass_kg"])


def agg_subplots(*grid, figsize, dpi=100, **kw):
    """A bare matplotlib Figure on the Agg canvas and its axes (no pyplot state,
    so writing plots never switches a notebook's backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(*grid, **kw)


def plot_fit(out_dir: str | os.PathLike, report: FitReport, target, title: str = "") -> list[str]:
    """``fit_overlay.png`` (target vs fitted curve) and ``fit_residuals.png``; returns the file names."""
    out_dir = Path(out_dir)
    col, to_unit = target.value_unit
    days = np.asarray(target.times_s) / 86400.0
    fig, ax = agg_subplots(figsize=(6.4, 4.0), dpi=100)
    ax.plot(report.fitted_times_s / 86400.0, report.fitted_values * to_unit, "-", color="C0", label="fitted model")
    yerr = None if target.sigma is None else np.asarray(target.sigma) * to_unit
    ax.errorbar(days, np.asarray(target.values) * to_unit, yerr=yerr, fmt="o", ms=4, color="C1", label="target")
    ax.set_xlabel("time (days)")
    ax.set_ylabel(col)
    label = ", ".join(f"{n} = {report.values[n]:.4g}" for n in report.names if n != "loss_multiplier")
    ax.set_title((title + "\n" if title else "") + label, fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "fit_overlay.png")
    fig, ax = agg_subplots(figsize=(6.4, 3.0), dpi=100)
    ax.axhline(0.0, color="0.6", lw=1)
    ax.plot(days, report.residuals, "o", ms=4, color="C3")
    ax.set_xlabel("time (days)")
    ax.set_ylabel("weighted residual" + (" (sigmas)" if target.sigma is not None else " (of max)"))
    fig.tight_layout()
    fig.savefig(out_dir / "fit_residuals.png")
    return ["fit_overlay.png", "fit_residuals.png"]
