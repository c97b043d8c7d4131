"""From a person's photos to a fit: the printed board, calibration, segmentation, hull, surface, photo table."""

from ._board import BOARD_DPI, PRINTED_SIZE_M, BoardSpec, board_image, board_points, check_board_fields, read_board, write_board
from ._calibration import MIN_CORNERS, MIN_PHOTOS, Calibration, Intrinsics, PhotoPose, calibrate, detect_board, read_cameras, read_photo, undistort, write_cameras
from ._segment import segment_photo, write_overlay
from ._visual_hull import MIN_VIEWS, visual_hull
from ._harmonics import harmonic_basis
from ._refine_surface import RefinedSurface, refine_surface
from ._photos import FIT_PX_LIMIT, PHOTO_COLUMNS, PHOTO_OUTLINE_ERROR_PX, PhotoTable, check_mass_units, fit_px, fit_view, fit_view_coverage, on_photo_clock, outline_floor_px, photo_names, photo_observations, plot_mass_fit, read_photo_table, write_fit_overlays

__all__ = [
    "BOARD_DPI", "PRINTED_SIZE_M", "BoardSpec", "board_image", "board_points", "check_board_fields", "read_board", "write_board",
    "MIN_CORNERS", "MIN_PHOTOS", "Calibration", "Intrinsics", "PhotoPose", "calibrate", "detect_board", "read_cameras",
    "read_photo", "undistort", "write_cameras",
    "segment_photo", "write_overlay",
    "MIN_VIEWS", "visual_hull", "RefinedSurface", "harmonic_basis", "refine_surface",
    "FIT_PX_LIMIT", "PHOTO_COLUMNS", "PHOTO_OUTLINE_ERROR_PX", "PhotoTable", "check_mass_units", "fit_px", "fit_view", "fit_view_coverage", "on_photo_clock", "outline_floor_px", "photo_names", "photo_observations",
    "plot_mass_fit", "read_photo_table", "write_fit_overlays",
]
