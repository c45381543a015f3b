"""BOP file formats: ``models_info.json``, ``scene_gt/camera/gt_info.json``, results CSV and detections JSON (mm on disk, m in memory)."""

from .atomic import atomic_path, remove_stale_temporaries
from .detections import best_detection, load_bop_detections, save_bop_detections
from .models_info import load_models_info, save_models_info
from .results import bop_dataset_name, bop_results_filename, bop_rows, read_bop_results, write_bop_results
from .scene import (
    load_scene_camera,
    load_scene_gt,
    load_scene_gt_info,
    save_scene_camera,
    save_scene_gt,
    save_scene_gt_info,
)

__all__ = [
    "atomic_path",
    "remove_stale_temporaries",
    "best_detection",
    "bop_dataset_name",
    "bop_results_filename",
    "bop_rows",
    "load_bop_detections",
    "load_models_info",
    "load_scene_camera",
    "load_scene_gt",
    "load_scene_gt_info",
    "read_bop_results",
    "save_bop_detections",
    "save_models_info",
    "save_scene_camera",
    "save_scene_gt",
    "save_scene_gt_info",
    "write_bop_results",
]
