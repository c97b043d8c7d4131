"""Fitting the withering simulator to observations: curves, silhouettes, photos.

The entry points are here; everything else is in the subpackage of its subject:

* `fitting.curves`: a mass or volume curve over time (targets, the curve objective, fit reports);
* `fitting.silhouettes`: masks over time from several cameras (cameras, the soft rasteriser, the
  loss, poses, `fit_silhouettes` and its options);
* `fitting.photos`: a person's photos on a printed board (calibration, segmentation, visual hull,
  surface refinement, the photo table);
* below them, `fitting.parameters` (what a fit may change) and `fitting.solvers` (the solvers,
  starts and intervals every fit shares).

Imports run one way: solvers, parameters <- curves <- silhouettes <- photos.
"""

from .silhouettes import Camera, Observation, load_manifest, look_at, orbit_cameras
from .curves import CurveTarget, FitReport, curve_target, fit_curve, load_curve, write_fit_json
from .parameters import FIT_PARAMETERS, ParameterSpace, make_patches, parse_parameter_names
from .silhouettes import Registration, SilhouetteFit, fit_silhouettes, initial_registration, silhouette_smoothness
from .silhouettes import LossOptions, NuisanceOptions
from .solvers import IntervalOptions, SolverOptions
from .photos import BoardSpec, calibrate, read_photo_table, refine_surface, segment_photo, visual_hull

# The public API: what these imports are for (and what `from fitting import *` gives). A new export goes
# here too (ruff's F401 says so); at most 30 names (tests/test_layering.py), the rest in the subpackages.
__all__ = [
    "Camera", "Observation", "load_manifest", "look_at", "orbit_cameras",
    "CurveTarget", "FitReport", "curve_target", "fit_curve", "load_curve", "write_fit_json",
    "FIT_PARAMETERS", "ParameterSpace", "make_patches", "parse_parameter_names",
    "Registration", "SilhouetteFit", "fit_silhouettes", "initial_registration", "silhouette_smoothness",
    "LossOptions", "NuisanceOptions", "IntervalOptions", "SolverOptions",
    "BoardSpec", "calibrate", "read_photo_table", "refine_surface", "segment_photo", "visual_hull",
]
