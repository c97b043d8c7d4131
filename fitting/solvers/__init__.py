"""The solvers and intervals every fit shares: optimistix least squares, starts, covariances."""

from ._solve import METHODS, SolveResult, column_scales, evaluate, jacobian, latin_hypercube_starts, pick_method, solve

__all__ = ["METHODS", "SolveResult", "column_scales", "evaluate", "jacobian", "latin_hypercube_starts", "pick_method", "solve"]
