"""pppkit.inference: checkpoints, ROI inference and the :class:`Predictor` — torch only.

- :func:`load_checkpoint` / :func:`net_from_checkpoint` — read a ``pppkit-train`` checkpoint
  safely (``weights_only=True``) and rebuild its model from the stored config, instantiating only
  trusted callables;
- :func:`predict_rois` — the one inference path (validation, evaluation, Predictor): the model's
  output and both solvers;
- :class:`Predictor` — image + K + boxes + object ids → 6D poses, cropping the checkpoint's ROIs.

Importing this package loads neither Lightning nor the simulator.
"""

from pppkit.inference.checkpoint import NET_PREFIX, CheckpointError, load_checkpoint, load_weights, net_from_checkpoint
from pppkit.inference.predictor import Predictor, RawImageOptions, image_to_quad
from pppkit.inference.rois import METHODS, STAGES, RoiPrediction, predict_rois

__all__ = [
    "METHODS",
    "NET_PREFIX",
    "STAGES",
    "CheckpointError",
    "Predictor",
    "RawImageOptions",
    "RoiPrediction",
    "image_to_quad",
    "load_checkpoint",
    "load_weights",
    "net_from_checkpoint",
    "predict_rois",
]
