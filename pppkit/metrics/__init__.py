"""Pose and geometry metrics: ADD(-S), rotation/translation errors, MSSD/MSPD, normal errors, PoseEvaluator."""

from .bop import MSPD_THRESHOLDS, MSSD_THRESHOLDS, average_recall, mspd, mssd
from .evaluator import PoseEstimates, PoseEvaluator, PoseTargets
from .normals import NORMAL_THRESHOLDS, normal_angles, normal_errors, summarise_angles
from .pose import (
    KDTREE_MIN_POINTS,
    add,
    add_or_adds,
    add_s,
    adds_recall,
    projection_error,
    rotation_error,
    translation_error,
    within_deg_cm,
)

__all__ = [
    "KDTREE_MIN_POINTS",
    "MSPD_THRESHOLDS",
    "MSSD_THRESHOLDS",
    "NORMAL_THRESHOLDS",
    "PoseEstimates",
    "PoseEvaluator",
    "PoseTargets",
    "add",
    "add_or_adds",
    "add_s",
    "adds_recall",
    "average_recall",
    "mspd",
    "mssd",
    "normal_angles",
    "normal_errors",
    "projection_error",
    "rotation_error",
    "summarise_angles",
    "translation_error",
    "within_deg_cm",
]
