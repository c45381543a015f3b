"""One inference path shared by validation, evaluation and the :class:`~pppkit.inference.Predictor`.

Given a batch of ROIs (the keys of ``docs/architecture.md``), run PPP-Net and turn its output into
egocentric poses with the learned Patch-PnP head and with classical RANSAC-PnP on the predicted NOCS.
Keeping this in one function is what makes evaluation and the Predictor give the same poses.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

from pppkit.models import PPPNetOutput
from pppkit.pnp import PoseResult, dense_ransac_pnp

__all__ = ["METHODS", "STAGES", "RoiPrediction", "predict_rois"]

METHODS: tuple[str, ...] = ("patch", "ransac")
STAGES: tuple[str, ...] = ("priors", "network", "patch", "ransac")


@dataclass
class RoiPrediction:
    """PPP-Net output for a batch of ROIs and the poses of each solver.

    Attributes:
        output: the network output (``PPPNetOutput``: mask logits, normals, NOCS, rot6d, R_allo, site).
        poses: solver name (``"patch"``, ``"ransac"``) → :class:`~pppkit.pnp.PoseResult` (egocentric,
            original camera ``K``).
        time_ms: stage → milliseconds per ROI: ``priors`` (physical priors), ``network`` (fusion,
            encoders, decoder, dense heads), ``patch`` (Patch-PnP head + SITE/allocentric decoding),
            ``ransac`` (OpenCV RANSAC-PnP on the predicted NOCS).
        priors: the physical priors computed by the network's first layer (``PolarPriorsResult``),
            None for the ``rgb`` variant.
    """

    output: Any
    poses: dict[str, PoseResult]
    time_ms: dict[str, float] = field(default_factory=dict)
    priors: Any = None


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
    net: torch.nn.Module,
    batch: Mapping[str, Tensor],
    methods: Sequence[str] = METHODS,
    ransac: Mapping[str, Any] | None = None,
) -> RoiPrediction:
    """Run PPP-Net on a batch of ROIs and solve the pose with each requested method.

    Args:
        net: a ``pppkit.models.PPPNet`` (in eval mode for deterministic results).
        batch: ROI batch with at least ``quad (B, 4, C, S, S)``, ``eta (B,)``, ``coords2d (B, 2, s, s)``,
            ``extents (B, 3)``, ``K (B, 3, 3)``, ``K_roi (B, 3, 3)``, ``roi_center (B, 2)``, ``roi_size (B,)``.
        methods: solvers to run, any of ``"patch"`` (learned head) and ``"ransac"`` (OpenCV RANSAC-PnP
            on the predicted NOCS inside the predicted mask).
        ransac: keyword arguments of :func:`pppkit.pnp.dense_ransac_pnp` (``mask_threshold``,
            ``reproj_threshold``, ``iterations``, ...).

    Returns:
        :class:`RoiPrediction` with the network output and one :class:`~pppkit.pnp.PoseResult` per method.
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"methods: unknown solver(s) {unknown}, expected a subset of {METHODS}")
    quad = batch["quad"]
    if quad.dim() != 5 or quad.shape[1] != 4:
        raise ValueError(f"batch['quad']: expected (B, 4, C, S, S), got {tuple(quad.shape)}")
    net.check_inputs(quad, batch["eta"], batch["coords2d"], batch["extents"], batch["K_roi"])
    B = quad.shape[0]
    device = quad.device
    times: dict[str, float] = {}

    # The network's stages one by one (exactly what PPPNet.forward composes) so each can be timed.
    t0 = _tick(device)
    priors = net.compute_priors(quad, batch["eta"], batch["K_roi"])
    t1 = _tick(device)
    maps = net.decode(net.encode(quad, priors))
    t2 = _tick(device)
    head = net.pnp(net.pnp_input(maps, batch["coords2d"]), batch["extents"])
    out = PPPNetOutput.from_parts(maps, head)
    t3 = _tick(device)
    times["priors"] = (t1 - t0) * 1e3 / B
    times["network"] = (t2 - t1) * 1e3 / B
    head_ms = (t3 - t2) * 1e3
    poses: dict[str, PoseResult] = {}
    if "patch" in methods:
        t0 = _tick(device)
        R, t = net.decode_pose(out, batch["K"], batch["roi_center"], batch["roi_size"])
        elapsed = head_ms + (_tick(device) - t0) * 1e3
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
    return RoiPrediction(output=out, poses=poses, time_ms=times, priors=priors)
