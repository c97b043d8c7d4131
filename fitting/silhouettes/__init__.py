"""Fitting masks over time from several cameras: cameras, the soft rasteriser, the loss, poses, the fit."""

from ._camera import Camera, camera_from_description, look_at, orbit_cameras, project, world_to_camera
from ._camera import camera_from_opencv, camera_to_opencv, opencv_to_pixels, opengl_to_pixels, pixels_to_opencv, pixels_to_opengl
from ._manifest import Observation, load_manifest, read_mask, write_manifest, write_mask
from ._masks import masks_from_photos, photo_to_mask
from ._raster import edge_adjacency, hard_silhouette, pair_capacity, soft_silhouette, tile_occupancy, tile_pairs
from ._loss import boundary_distance_map, contour_loss, soft_iou_loss, soft_target
from ._registration import POSE_COMPONENTS, SCALED_POSE_COMPONENTS, Registration, apply_pose, initial_registration, triangulate_centroid
from ._space import FitSpace, SilhouetteData, silhouette_data
from ._objective import SilhouetteObjective, jacobian_by_columns
from ._options import LossOptions, NuisanceOptions
from ._fit import SILHOUETTE_SMOOTHNESS, SilhouetteFit, fit_silhouettes, plot_overlays, silhouette_smoothness

__all__ = [
    "Camera", "camera_from_description", "look_at", "orbit_cameras", "project", "world_to_camera",
    "camera_from_opencv", "camera_to_opencv", "opencv_to_pixels", "opengl_to_pixels", "pixels_to_opencv", "pixels_to_opengl",
    "Observation", "load_manifest", "read_mask", "write_manifest", "write_mask",
    "masks_from_photos", "photo_to_mask",
    "edge_adjacency", "hard_silhouette", "pair_capacity", "soft_silhouette", "tile_occupancy", "tile_pairs",
    "boundary_distance_map", "contour_loss", "soft_iou_loss", "soft_target",
    "POSE_COMPONENTS", "SCALED_POSE_COMPONENTS", "Registration", "apply_pose", "initial_registration", "triangulate_centroid",
    "SILHOUETTE_SMOOTHNESS", "FitSpace", "SilhouetteData", "SilhouetteFit", "SilhouetteObjective", "fit_silhouettes",
    "jacobian_by_columns", "plot_overlays", "silhouette_data", "silhouette_smoothness", "LossOptions", "NuisanceOptions",
]
