"""How a fit solves and what intervals it reports: declared option objects (as optimistix takes a
solver object), checked when they are made."""

from __future__ import annotations

import dataclasses
import math

from wither_jax import WitherInputError

from ._solve import SOLVERS


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """The solver of a fit (`fitting.solvers.solve`).

    Attributes:
        method: ``"auto"`` (Levenberg-Marquardt; BFGS for the loss-multiplier field), ``"lm"``,
            ``"gauss-newton"`` or ``"bfgs"``.
        max_steps: the solver's step limit.
        multistart: extra Latin-hypercube starts (`fitting.solvers.latin_hypercube_starts`).
        seed: the seed of the hypercube (and of a fit's skin patches).
        rtol, atol: the solver's tolerances (None: by dtype).
    """

    method: str = "auto"
    max_steps: int = 50
    multistart: int = 0
    seed: int = 0
    rtol: float | None = None
    atol: float | None = None

    def __post_init__(self):
        if self.method not in SOLVERS:
            raise WitherInputError(f"unknown solver {self.method!r}; choose one of {', '.join(SOLVERS)}")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise WitherInputError(f"max_steps must be a positive integer, got {self.max_steps!r}")
        if not (isinstance(self.multistart, int) and self.multistart >= 0):
            raise WitherInputError(f"multistart must be an integer >= 0, got {self.multistart!r}")
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise WitherInputError(f"{name} must be a positive number or None, got {v!r}")


@dataclasses.dataclass(frozen=True)
class IntervalOptions:
    """The 95 % intervals a fit reports (`fitting.solvers._uncertainty`).

    Attributes:
        kind: ``"cluster"`` (default): from the cluster-robust covariance, residuals free to
            correlate within each camera's ``cluster_px``-square pixel tiles over all times;
            ``"gauss-newton"``: every informative pixel independent (narrower). Both standard
            errors are reported either way.
        cluster_px: the clusters' tile size, pixels.
        outline_error: silhouette fits: add the outline's model error to the intervals (default):
            each time's outline taken as wrong by the RMS of the px by which the fitted
            silhouettes stand dilated or eroded against that time's masks, independently between
            times (`fitting.silhouettes._intervals._outline_error`); a turn's interval also by the turn
            that changes its silhouettes as much as that error (near-symmetric fruit: wide, and
            reported as not identified). False: the statistical intervals alone.
        outline_floor_px: silhouette fits with ``outline_error``: the least outline error of
            each observation, px of the fit views, independent between observations (a time of
            n observations gets at least this over sqrt(n); default 0: the residuals' alone). The
            residuals show only what the fit could not take up: a size error of one time that
            the physics follows (a segmentation's rim that differs by photo) leaves none. Where an
            independent measurement gives it (`fitting.photos.PHOTO_OUTLINE_ERROR_PX`), give it here.
        rest_from_first: silhouette fits with ``outline_error``: the rest mesh was measured from
            the earliest time's masks (`wither photos`), so that time's outline error moves every
            later time's predicted outline too, and is counted so (default False: the mesh is given).
    """

    kind: str = "cluster"
    cluster_px: int = 16
    outline_error: bool = True
    outline_floor_px: float = 0.0
    rest_from_first: bool = False

    def __post_init__(self):
        if self.kind not in ("cluster", "gauss-newton"):
            raise WitherInputError(f"intervals must be 'cluster' or 'gauss-newton', got {self.kind!r}")
        if not (isinstance(self.cluster_px, int) and self.cluster_px >= 1):
            raise WitherInputError(f"cluster_px must be a positive integer, got {self.cluster_px!r}")
        if not (isinstance(self.outline_floor_px, (int, float)) and math.isfinite(self.outline_floor_px) and self.outline_floor_px >= 0):
            raise WitherInputError(f"outline_floor_px must be a number of pixels >= 0, got {self.outline_floor_px!r}")
