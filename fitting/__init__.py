"""Fitting the withering simulator to observations: differentiable silhouettes."""

from ._camera import Camera, camera_from_description, look_at, orbit_cameras, project, world_to_camera
from ._manifest import Observation, load_manifest, read_mask, write_manifest, write_mask
from ._masks import masks_from_photos, photo_to_mask
from ._raster import hard_silhouette, soft_silhouette, tile_occupancy
from ._silhouette_loss import boundary_distance_map, contour_loss, soft_iou_loss
