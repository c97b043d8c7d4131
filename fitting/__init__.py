"""Fitting the withering simulator to observations: differentiable silhouettes."""

from ._camera import Camera, camera_from_description, look_at, orbit_cameras, project, world_to_camera
from ._camera import camera_from_opencv, camera_to_opencv, opencv_to_pixels, opengl_to_pixels, pixels_to_opencv, pixels_to_opengl
from ._manifest import Observation, load_manifest, read_mask, write_manifest, write_mask
from ._masks import masks_from_photos, photo_to_mask
from ._raster import edge_adjacency, hard_silhouette, pair_capacity, soft_silhouette, tile_occupancy, tile_pairs
from ._silhouette_loss import boundary_distance_map, contour_loss, soft_iou_loss, soft_target

# Curve fitting (targets, parameters, skin patches, solvers, reports).
from ._targets import CurveTarget, curve_target, load_curve, write_curve, TIME_UNITS, VALUE_UNITS
from ._parameters import PARAMETERS, ParameterSpace, ParameterSpec, parse_parameter_names
from ._patches import SkinPatches, make_patches, patch_to_faces, smoothness_residuals
from ._simulate_curve import CurveSimulator, simulate_curve, steps_for
from ._objective import CurveData, CurveObjective, curve_data
from ._solve import METHODS, SolveResult, column_scales, evaluate, jacobian, latin_hypercube_starts, pick_method, solve
from ._report import FitReport, analyse, fit_json, plot_fit, versions, write_fit_json, write_fitted_curve, write_residuals, write_silhouette_curve
from ._fit_curve import fit_curve

# Silhouette fitting (masks over time from several cameras).
from ._silhouette_fit import (
    SILHOUETTE_SMOOTHNESS,
    FitSpace,
    SilhouetteData,
    SilhouetteFit,
    SilhouetteObjective,
    fit_silhouettes,
    jacobian_by_columns,
    plot_overlays,
    silhouette_data,
    silhouette_smoothness,
)
from ._registration import POSE_COMPONENTS, SCALED_POSE_COMPONENTS, Registration, apply_pose, initial_registration, triangulate_centroid

# Camera calibration from photos of a printed ChArUco board.
from ._board import BOARD_DPI, PRINTED_SIZE_M, BoardSpec, board_image, board_points, check_board_fields, read_board, write_board
from ._calibration import MIN_CORNERS, MIN_PHOTOS, Calibration, Intrinsics, PhotoPose, calibrate, detect_board, read_cameras, read_photo, undistort, write_cameras

# A rest mesh from photos: segmentation on the board, visual hull.
from ._segment import segment_photo, write_overlay
from ._visual_hull import MIN_VIEWS, visual_hull
from ._refine_surface import RefinedSurface, harmonic_basis, refine_surface

# The public API: what these imports are for (and what `from fitting import *` gives). A new export goes
# here too (ruff's F401 says so).
__all__ = [
    "Camera", "camera_from_description", "look_at", "orbit_cameras", "project", "world_to_camera",
    "camera_from_opencv", "camera_to_opencv", "opencv_to_pixels", "opengl_to_pixels", "pixels_to_opencv", "pixels_to_opengl",
    "Observation", "load_manifest", "read_mask", "write_manifest", "write_mask",
    "masks_from_photos", "photo_to_mask",
    "edge_adjacency", "hard_silhouette", "pair_capacity", "soft_silhouette", "tile_occupancy", "tile_pairs",
    "boundary_distance_map", "contour_loss", "soft_iou_loss", "soft_target",
    "CurveTarget", "curve_target", "load_curve", "write_curve", "TIME_UNITS", "VALUE_UNITS",
    "PARAMETERS", "ParameterSpace", "ParameterSpec", "parse_parameter_names",
    "SkinPatches", "make_patches", "patch_to_faces", "smoothness_residuals",
    "CurveSimulator", "simulate_curve", "steps_for",
    "CurveData", "CurveObjective", "curve_data",
    "METHODS", "SolveResult", "column_scales", "evaluate", "jacobian", "latin_hypercube_starts", "pick_method", "solve",
    "FitReport", "analyse", "fit_json", "plot_fit", "versions", "write_fit_json", "write_fitted_curve", "write_residuals",
    "write_silhouette_curve",
    "fit_curve",
    "SILHOUETTE_SMOOTHNESS", "FitSpace", "SilhouetteData", "SilhouetteFit", "SilhouetteObjective", "fit_silhouettes",
    "jacobian_by_columns", "plot_overlays", "silhouette_data", "silhouette_smoothness",
    "POSE_COMPONENTS", "SCALED_POSE_COMPONENTS", "Registration", "apply_pose", "initial_registration", "triangulate_centroid",
    "BOARD_DPI", "PRINTED_SIZE_M", "BoardSpec", "board_image", "board_points", "check_board_fields", "read_board", "write_board",
    "MIN_CORNERS", "MIN_PHOTOS", "Calibration", "Intrinsics", "PhotoPose", "calibrate", "detect_board", "read_cameras",
    "read_photo", "undistort", "write_cameras",
    "segment_photo", "write_overlay",
    "MIN_VIEWS", "visual_hull", "RefinedSurface", "harmonic_basis", "refine_surface",
    "PHOTO_COLUMNS", "PhotoTable", "check_mass_units", "fit_view", "on_photo_clock", "photo_names", "photo_observations", "plot_mass_fit",
    "read_photo_table", "write_fit_overlays",
]

# From a person's photos to a fit: the photo table, cropped views, overlays, scale checks.
from ._photos import PHOTO_COLUMNS, PhotoTable, check_mass_units, fit_view, on_photo_clock, photo_names, photo_observations, plot_mass_fit, read_photo_table, write_fit_overlays
