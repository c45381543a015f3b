"""What a test-set evaluation measured: the one record :mod:`~pppkit.reporting.evaluation` writes and the report reads."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["EvalResult"]


@dataclass
class EvalResult:
    """What :func:`evaluate` measured and wrote.

    Attributes:
        metrics: ``PoseEvaluator.to_json()`` (per object and mean, per solver).
        timing_ms: stage → median milliseconds per ROI over the batches (``network``,
            ``patch``, ``ransac``).
        num_rois: number of evaluated ROIs.
        files: name → path of what was written (BOP CSVs, pictures).
        details_md: :func:`~pppkit.reporting.report.evaluator_markdown` (all figures, incl. MSSD / MSPD, 2D projection).
        poses: solver → dict of stacked per-ROI arrays (``obj_id``, ``scene_id``, ``im_id``, ``R``, ``t``,
            ``success``), in dataset order; what the BOP CSV holds, before dropping failures.
    """

    metrics: dict[str, Any]
    timing_ms: dict[str, float]
    num_rois: int
    details_md: str = ""
    files: dict[str, Path] = field(default_factory=dict)
    poses: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
