"""pppkit.geometry: pose parameterisations (6D rotation, allocentric, SITE) ROI geometry and object symmetries.

Conventions: OpenCV camera (x right, y down, z forward), pixel centres at integer coordinates,
metres, radians. Quaternion / axis-angle conversions, projection and point transforms come from
kornia (``kornia.geometry.conversions``, ``kornia.geometry.camera.project_points``,
``kornia.geometry.linalg.transform_points``); this package adds only what kornia lacks.
"""

from pppkit.geometry.box import BoxViews, render_box_nocs, sample_box_views
from pppkit.geometry.camera import inverse_3x3
from pppkit.geometry.points import project_points, transform_points
from pppkit.geometry.roi import (
    bbox_to_roi,
    coordinate_map,
    crop_roi,
    crop_roi_coverage,
    crop_roi_masked,
    dynamic_zoom_in,
    roi_intrinsics,
    roi_pixel_grid,
)
from pppkit.geometry.rotation import (
    allocentric_correction,
    allocentric_to_egocentric,
    egocentric_to_allocentric,
    matrix_to_rot6d,
    rot6d_to_matrix,
)
from pppkit.geometry.symmetry import pad_symmetries, symmetry_transforms
from pppkit.geometry.translation import site_decode, site_encode
from pppkit.geometry.vectors import normalize_vectors
from pppkit.geometry.window import TARGET_KINDS, RoiConfig, clip_window, roi_window

__all__ = [
    "TARGET_KINDS",
    "BoxViews",
    "RoiConfig",
    "allocentric_correction",
    "allocentric_to_egocentric",
    "bbox_to_roi",
    "clip_window",
    "coordinate_map",
    "crop_roi",
    "crop_roi_coverage",
    "crop_roi_masked",
    "dynamic_zoom_in",
    "egocentric_to_allocentric",
    "inverse_3x3",
    "matrix_to_rot6d",
    "normalize_vectors",
    "pad_symmetries",
    "project_points",
    "render_box_nocs",
    "roi_intrinsics",
    "roi_pixel_grid",
    "roi_window",
    "rot6d_to_matrix",
    "sample_box_views",
    "site_decode",
    "site_encode",
    "symmetry_transforms",
    "transform_points",
]
