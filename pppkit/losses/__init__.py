"""Training objectives of PPP-Net: symmetry transforms, point matching, pose and geometry losses, pose consistency of the maps."""

from .consistency import TranslationFitLoss, translation_fit_loss
from .geometry import GeometryLoss, mask_loss, nocs_loss, normals_loss
from .pose import PoseLoss, center_depth_loss, point_matching_loss

__all__ = [
    "GeometryLoss",
    "PoseLoss",
    "TranslationFitLoss",
    "center_depth_loss",
    "mask_loss",
    "nocs_loss",
    "normals_loss",
    "point_matching_loss",
    "translation_fit_loss",
]
