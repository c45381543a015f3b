"""One inference path shared by validation, evaluation and the :class:`~pppkit.inference.Predictor`.

Given a batch of ROIs (the keys of ``docs/architecture.md``), run a pose model
(:class:`~pppkit.models.PoseModel`) and turn its output into egocentric poses with its learned
PnP head and with classical RANSAC-PnP on the predicted NOCS.
Keeping this in one function is what makes evaluation and the Predictor give the same poses.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

from pppkit.models import PoseModel, PoseOutput
from pppkit.pnp import PoseResult, dense_ransac_pnp

__all__ = ["METHODS", "STAGES", "RoiPrediction", "predict_rois"]

METHODS: tuple[str, ...] = ("patch", "ransac")
STAGES: tuple[str, ...] = ("network", "patch", "ransac")


@dataclass
class RoiPrediction:
    """A pose model's output for a batch of ROIs and the poses of each solver.

    Attributes:
        output: the model's :class:`~pppkit.models.PoseOutput` (mask logits, NOCS, normals or None,
            the learned head's rot6d / R_allo / SITE or None, the priors or None).
        poses: solver name (``"patch"``, ``"ransac"``) → :class:`~pppkit.pnp.PoseResult` (egocentric,
            original camera ``K``).
        time_ms: stage → milliseconds per ROI: ``network`` (the model's dense stage
            :meth:`~pppkit.models.PoseModel.maps`: for PPP-Net the physical priors, input blocks,
            encoders, decoder and dense heads), ``patch`` (the learned PnP head + SITE/allocentric
            decoding), ``ransac`` (OpenCV RANSAC-PnP on the predicted NOCS).
    """

    output: PoseOutput
    poses: dict[str, PoseResult]
    time_ms: dict[str, float] = field(default_factory=dict)


def _tick(device: torch.device) -> float:
    """Wall clock after the device finished its queued work (CUDA kernels run asynchronously)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


def _patch_result(R: Tensor, t: Tensor, elapsed_ms: float) -> PoseResult:
    """Wrap Patch-PnP's decoded pose in the common result type (non-finite poses are failures)."""
    B = R.shape[0]
    ok = torch.isfinite(R).flatten(1).all(1) & torch.isfinite(t).all(1)
    nan = torch.full_like(R, float("nan"))
    R = torch.where(ok[:, None, None], R, nan)
    t = torch.where(ok[:, None], t, torch.full_like(t, float("nan")))
    return PoseResult(
        R=R,
        t=t,
        success=ok,
        inliers=torch.zeros(B, dtype=torch.int64, device=R.device),
        residual=torch.full((B,), float("nan"), dtype=R.dtype, device=R.device),
        time_ms=torch.full((B,), elapsed_ms / max(B, 1), dtype=R.dtype, device=R.device),
    )


@torch.no_grad()
def predict_rois(
    net: PoseModel,
    batch: Mapping[str, Tensor],
    methods: Sequence[str] = METHODS,
    ransac: Mapping[str, Any] | None = None,
) -> RoiPrediction:
    """Run a pose model on a batch of ROIs and solve the pose with each requested method.

    Args:
        net: a :class:`~pppkit.models.PoseModel` (in eval mode for deterministic results).
        batch: ROI batch with the model's inputs (:data:`~pppkit.models.POSE_INPUT_KEYS`) and
            ``K (B, 3, 3)``, ``roi_center (B, 2)``, ``roi_size (B,)``.
        methods: solvers to run, any of ``"patch"`` (the learned head; needs a model with one) and
            ``"ransac"`` (OpenCV RANSAC-PnP on the predicted NOCS inside the predicted mask).
        ransac: keyword arguments of :func:`pppkit.pnp.dense_ransac_pnp` (``mask_threshold``,
            ``reproj_threshold``, ``iterations``, ...).

    Returns:
        :class:`RoiPrediction` with the model output and one :class:`~pppkit.pnp.PoseResult` per method.
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"methods: unknown solver(s) {unknown}, expected a subset of {METHODS}")
    if "patch" in methods and not net.predicts_pose:
        raise ValueError(
            f"methods: 'patch' needs a learned PnP head, and {type(net).__name__} has none: use methods=['ransac']"
        )
    net.check_inputs(batch)
    B = batch["quad"].shape[0]
    device = batch["quad"].device
    times: dict[str, float] = {}

    # The model's two stages one by one (exactly what PoseModel.forward composes) so each can be timed.
    t0 = _tick(device)
    out = net.maps(batch)
    t1 = _tick(device)
    out = net.head(out, batch)
    t2 = _tick(device)
    times["network"] = (t1 - t0) * 1e3 / B
    poses: dict[str, PoseResult] = {}
    if "patch" in methods:
        R, t = net.decode_pose(out, batch["K"], batch["roi_center"], batch["roi_size"])
        elapsed = (t2 - t1) * 1e3 + (_tick(device) - t2) * 1e3
        poses["patch"] = _patch_result(R, t, elapsed)
        times["patch"] = elapsed / B
    if "ransac" in methods:
        t0 = _tick(device)
        poses["ransac"] = dense_ransac_pnp(
            out.nocs,
            torch.sigmoid(out.mask_logits),
            batch["extents"],
            batch["K"],
            batch["roi_center"],
            batch["roi_size"],
            **dict(ransac or {}),
        )
        times["ransac"] = (_tick(device) - t0) * 1e3 / B
    return RoiPrediction(output=out, poses=poses, time_ms=times)
