"""ROI windows of frames: the ROI geometry every consumer shares and the pixel window an ROI reads.

:class:`RoiConfig` is one frozen value held by the datasets, the DataModule, the checkpoint and
the :class:`~pppkit.inference.Predictor` (the config node ``data.roi``), so training, evaluation
and serving cut the same ROIs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from pppkit.geometry.roi import bbox_to_roi, dynamic_zoom_in

__all__ = ["TARGET_KINDS", "RoiConfig", "clip_window", "roi_window"]

#: How the output-grid targets are made from the full-resolution maps (:attr:`RoiConfig.targets`).
TARGET_KINDS = ("coverage", "nearest")


def _jitter_box(bbox: Tensor, jitter: float, generator: torch.Generator) -> Tensor:
    if jitter <= 0:
        return bbox
    u = torch.rand(4, generator=generator, dtype=bbox.dtype) * 2 - 1
    wh = bbox[2:].clamp_min(1.0)
    return torch.cat([bbox[:2] + u[:2] * jitter * wh, wh * (1 + u[2:] * jitter).clamp_min(0.1)])


@dataclass(frozen=True)
class RoiConfig:
    """Geometry of the ROIs cut from frames: sizes, padding, dynamic zoom-in and test-time jitter.

    One frozen value shared by the datasets, the DataModule and the
    :class:`~pppkit.inference.Predictor` (the config node ``data.roi``).

    Args:
        in_size: ROI input side ``S`` (paper 256).
        out_size: output map side ``s`` (paper 64).
        padding: ROI side relative to the longer box side.
        zoom_scale: range of the ROI side's scale under dynamic zoom-in (training).
        zoom_shift: largest shift of the ROI centre under zoom-in, as a fraction of the box size.
        bbox_jitter: test-time box jitter (fraction of the box size).
        targets: the output-grid ground truth: ``"coverage"`` (default) makes each cell's mask its
            covered area fraction and its NOCS / normals the coverage-weighted means
            (:func:`~pppkit.geometry.crop_roi_coverage`); ``"nearest"`` samples the mask at the cell
            centre (0 or 1) and the maps bilinearly among valid pixels
            (:func:`~pppkit.geometry.crop_roi_masked`), which loses parts thinner than a cell.

    Example:
        >>> RoiConfig(in_size=128, out_size=32).padding
        1.5
    """

    in_size: int = 256
    out_size: int = 64
    padding: float = 1.5
    zoom_scale: tuple[float, float] = (0.75, 1.25)
    zoom_shift: float = 0.25
    bbox_jitter: float = 0.0
    targets: str = "coverage"

    def __post_init__(self) -> None:
        if self.in_size < 1 or self.out_size < 1:
            raise ValueError(f"in_size and out_size must be >= 1, got {self.in_size}, {self.out_size}")
        if self.targets not in TARGET_KINDS:
            raise ValueError(f"targets must be one of {TARGET_KINDS} (data.roi.targets), got {self.targets!r}")
        object.__setattr__(self, "in_size", int(self.in_size))
        object.__setattr__(self, "out_size", int(self.out_size))
        object.__setattr__(self, "padding", float(self.padding))
        object.__setattr__(self, "zoom_scale", tuple(float(z) for z in self.zoom_scale))
        object.__setattr__(self, "zoom_shift", float(self.zoom_shift))
        object.__setattr__(self, "bbox_jitter", float(self.bbox_jitter))

    @classmethod
    def from_any(cls, roi: RoiConfig | Mapping[str, Any] | None) -> RoiConfig:
        """A :class:`RoiConfig` from itself, a mapping of its fields (a config node) or None (the defaults).

        Example:
            >>> RoiConfig.from_any({"in_size": 64, "out_size": 16, "zoom_scale": [0.9, 1.1]}).zoom_scale
            (0.9, 1.1)
        """
        if roi is None or isinstance(roi, RoiConfig):
            return roi or cls()
        if not isinstance(roi, Mapping):
            raise TypeError(f"roi: expected a RoiConfig or a mapping of its fields, got {type(roi).__name__}")
        unknown = sorted(set(roi) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"roi: unknown keys {unknown}; a RoiConfig has {sorted(cls.__dataclass_fields__)}")
        return cls(**roi)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for configs and checkpoints (:meth:`from_any` reads it back).

        Example:
            >>> RoiConfig.from_any(RoiConfig(32, 8).to_dict()) == RoiConfig(32, 8)
            True
        """
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def square(
        self, boxes: Tensor, *, zoom_in: bool = False, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """Square ROIs of ``(N, 4)`` xywh boxes: centres ``(N, 2)`` and sides ``(N,)`` (at least 2 pixels).

        Zoom-in (training) draws the ROI with :func:`~pppkit.geometry.dynamic_zoom_in`; otherwise
        the box, jittered when ``bbox_jitter > 0``, is padded with
        :func:`~pppkit.geometry.bbox_to_roi`.

        Example:
            >>> RoiConfig().square(torch.tensor([[100.0, 50.0, 20.0, 10.0]]))
            (tensor([[110.,  55.]]), tensor([30.]))
        """
        boxes = boxes.to(torch.float32)
        if zoom_in:
            center, size = dynamic_zoom_in(boxes, self.padding, self.zoom_scale, self.zoom_shift, generator=generator)
        else:
            if self.bbox_jitter > 0:
                boxes = torch.stack([_jitter_box(b, self.bbox_jitter, generator) for b in boxes])
            center, size = bbox_to_roi(boxes, self.padding)
        return center, size.clamp_min(2.0)

    def window(self, bbox: np.ndarray | Sequence[float], *, zoom_in: bool = False) -> tuple[int, int, int, int]:
        """:func:`roi_window` of ``bbox`` under this geometry (zoom-in for training, else jitter)."""
        return roi_window(bbox, self, zoom_in=zoom_in)


def roi_window(
    bbox: np.ndarray | Sequence[float], roi: RoiConfig | None = None, *, zoom_in: bool = False
) -> tuple[int, int, int, int]:
    """Pixel window ``(x0, y0, x1, y1)`` (end exclusive, not clipped to the image) that every ROI
    :func:`make_sample` can draw for ``bbox`` with the geometry ``roi`` reads from.

    Bounds the ROI's centre and side over all draws (zoom-in: centre within ``zoom_shift · (w, h)``
    of the box centre, side up to ``padding · max(w, h) · zoom_scale[1]``; test-time jitter alike),
    then adds the bilinear taps and two pixels for float32 rounding. Cropping the frame to it
    (:class:`~pppkit.data.PolarPoseDataset` does) changes no pixel any ROI reads.

    Args:
        bbox: ``(4,)`` xywh box in full-image pixels.
        roi: the ROI geometry (default ``RoiConfig()``); zoom_in: as :func:`make_sample`.

    Returns:
        ``(x0, y0, x1, y1)`` integers.

    Example:
        >>> roi_window([100.0, 50.0, 20.0, 10.0], RoiConfig(padding=1.5))  # ROI centre (110, 55), side 30
        (93, 38, 128, 73)
    """
    roi = RoiConfig() if roi is None else roi
    padding, zoom_scale, zoom_shift, bbox_jitter = roi.padding, roi.zoom_scale, roi.zoom_shift, roi.bbox_jitter
    x, y, w, h = (float(v) for v in np.asarray(bbox, dtype=np.float64).reshape(4))
    if zoom_in:
        dev = np.array([zoom_shift * w, zoom_shift * h])
        side = padding * max(w, h) * float(zoom_scale[1])
    elif bbox_jitter > 0:
        wh = np.maximum([w, h], 1.0)  # the jitter's clamp
        dev = 2.0 * bbox_jitter * wh + 1.0
        side = padding * float(wh.max()) * (1.0 + bbox_jitter)
    else:
        dev = np.zeros(2)
        side = padding * max(w, h)
    reach = dev + 0.5 * max(side, 2.0)  # make_sample's clamp of the side
    center = np.array([x + 0.5 * w, y + 0.5 * h])
    low = np.floor(center - reach).astype(int) - 2
    high = np.ceil(center + reach).astype(int) + 3
    return int(low[0]), int(low[1]), int(high[0]), int(high[1])


def clip_window(window: Sequence[int], height: int, width: int) -> tuple[int, int, int, int]:
    """A :func:`roi_window` clipped to an image of ``height`` x ``width`` (at least one pixel).

    Example:
        >>> clip_window((-5, 10, 40, 300), 240, 320)
        (0, 10, 40, 240)
    """
    x0, y0 = min(max(int(window[0]), 0), width - 1), min(max(int(window[1]), 0), height - 1)
    x1, y1 = max(min(int(window[2]), width), x0 + 1), max(min(int(window[3]), height), y0 + 1)
    return x0, y0, x1, y1
