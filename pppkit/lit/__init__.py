"""pppkit.lit: training, evaluation and inference of PPP-Net (Lightning + Hydra layer).

- :class:`PPPLitModule` — the LightningModule (paper loss, Adam + step decay, validation with
  Patch-PnP and RANSAC-PnP, normal errors);
- :func:`predict_rois` — the one inference path (network stages timed, both solvers);
- :func:`evaluate` / :func:`write_report` — test-set evaluation, ``report.md`` / ``report.json``,
  BOP results CSVs and pictures;
- :class:`Predictor` — plain-Python inference from a checkpoint (no Lightning, no Hydra);
- entry points ``pppkit-train``, ``pppkit-eval``, ``pppkit-render`` (:mod:`pppkit.lit.cli`) and
  ``pppkit-demo`` (:mod:`pppkit.lit.demo`).

Names are imported lazily, so ``from pppkit.lit import Predictor`` does not import Lightning.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "PPPLitModule": "pppkit.lit.module",
    "RoiPrediction": "pppkit.lit.inference",
    "predict_rois": "pppkit.lit.inference",
    "EvalResult": "pppkit.lit.evaluation",
    "evaluate": "pppkit.lit.evaluation",
    "write_report": "pppkit.lit.report",
    "Predictor": "pppkit.lit.predictor",
    "RawImageOptions": "pppkit.lit.predictor",
    "image_to_quad": "pppkit.lit.predictor",
    "CheckpointError": "pppkit.lit.checkpoint",
    "load_checkpoint": "pppkit.lit.checkpoint",
    "net_from_checkpoint": "pppkit.lit.checkpoint",
    "teacher_fraction": "pppkit.lit.teacher",
    "teacher_maps": "pppkit.lit.teacher",
    "teacher_samples": "pppkit.lit.teacher",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pppkit.lit' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
