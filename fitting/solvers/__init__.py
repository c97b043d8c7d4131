"""The solvers and intervals every fit shares: optimistix least squares, starts, covariances, options."""

from ._solve import SOLVERS, SolveResult, column_scales, evaluate, jacobian, latin_hypercube_starts, pick_method, solve
from ._options import IntervalOptions, SolverOptions

__all__ = ["SOLVERS", "SolveResult", "column_scales", "evaluate", "jacobian", "latin_hypercube_starts", "pick_method", "solve",
           "IntervalOptions", "SolverOptions"]
