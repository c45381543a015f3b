"""Training objectives of PPP-Net: symmetry transforms, point matching, pose and geometry losses."""

from .geometry import GeometryLoss, mask_loss, nocs_loss, normals_loss
from .pose import PoseLoss, center_depth_loss, point_matching_loss

__all__ = [
    "GeometryLoss",
    "PoseLoss",
    "center_depth_loss",
    "mask_loss",
    "nocs_loss",
    "normals_loss",
    "point_matching_loss",
]
