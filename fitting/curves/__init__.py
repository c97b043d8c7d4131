"""Fitting a mass or volume curve over time: targets, the curve simulator and objective, fit reports."""

from ._targets import TIME_UNITS, VALUE_UNITS, CurveTarget, curve_target, load_curve, write_curve
from ._simulate_curve import CurveSimulator, simulate_curve, steps_for
from ._objective import CurveData, CurveObjective, curve_data
from ._report import FitReport, analyse, fit_json, plot_fit, versions, write_fit_json, write_fitted_curve, write_residuals, write_silhouette_curve
from ._options import CurveOptions
from ._fit_curve import fit_curve

__all__ = [
    "TIME_UNITS", "VALUE_UNITS", "CurveTarget", "curve_target", "load_curve", "write_curve",
    "CurveSimulator", "simulate_curve", "steps_for",
    "CurveData", "CurveObjective", "curve_data",
    "FitReport", "analyse", "fit_json", "plot_fit", "versions", "write_fit_json", "write_fitted_curve", "write_residuals",
    "write_silhouette_curve",
    "CurveOptions", "fit_curve",
]
