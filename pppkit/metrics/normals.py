"""Surface-normal errors (mean, median angle and % of pixels under 11.25°, 22.5°, 30°)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["NORMAL_THRESHOLDS", "normal_angles", "normal_errors", "summarise_angles"]

#: Angle thresholds (degrees) of the "% of pixels under" figures.
NORMAL_THRESHOLDS = (11.25, 22.5, 30.0)
_KEYS = ("pct_11_25", "pct_22_5", "pct_30")


def normal_angles(pred: Tensor, gt: Tensor, mask: Tensor, threshold: float = 0.5) -> Tensor:
    """Angles (degrees) between predicted and ground-truth normals at the mask pixels of the batch.

    Both maps are normalised first; a zero-length prediction counts as 90°.

    Args:
        pred: predicted normals (B, 3, H, W).
        gt: ground-truth normals (B, 3, H, W).
        mask: (B, 1, H, W); pixels with ``mask > threshold`` count.
        threshold: mask threshold.

    Returns:
        (N,) degrees, pixels in batch-major, row-major order.

    Example:
        >>> gt = torch.zeros(1, 3, 1, 2); gt[:, 2] = -1
        >>> pred = gt.clone(); pred[0, :, 0, 1] = torch.tensor([1.0, 0.0, -1.0])
        >>> normal_angles(pred, gt, torch.ones(1, 1, 1, 2))
        tensor([ 0., 45.])
    """
    for name, x, c in (("pred", pred, 3), ("gt", gt, 3), ("mask", mask, 1)):
        if not isinstance(x, Tensor):
            raise TypeError(f"{name}: expected a Tensor, got {type(x).__name__}")
        if x.ndim != 4 or x.shape[1] != c or x.shape[0] != pred.shape[0] or x.shape[2:] != pred.shape[2:]:
            raise ValueError(
                f"{name}: expected shape ({pred.shape[0]}, {c}, {pred.shape[2]}, {pred.shape[3]}), got {tuple(x.shape)}"
            )
    cos = (F.normalize(pred, dim=1, eps=1e-12) * F.normalize(gt, dim=1, eps=1e-12)).sum(1)  # (B, H, W)
    return torch.rad2deg(torch.acos(cos.clamp(-1.0, 1.0)))[mask[:, 0] > threshold]


def summarise_angles(angles: Tensor) -> dict[str, Tensor]:
    """Mean, median (mean of the two middle values for even counts) and % under each threshold.

    Args:
        angles: (N,) degrees.

    Returns:
        dict of 0-d tensors ``mean``, ``median`` (degrees), ``pct_11_25``, ``pct_22_5``, ``pct_30``
        (percent); all NaN for N = 0.

    Example:
        >>> {k: round(float(v), 2) for k, v in summarise_angles(torch.tensor([5.0, 10.0, 25.0, 40.0])).items()}
        {'mean': 20.0, 'median': 17.5, 'pct_11_25': 50.0, 'pct_22_5': 50.0, 'pct_30': 75.0}
    """
    if angles.ndim != 1:
        raise ValueError(f"angles: expected shape (N,), got {tuple(angles.shape)}")
    n = angles.shape[0]
    if n == 0:
        nan = angles.new_tensor(math.nan)
        return {k: nan.clone() for k in ("mean", "median", *_KEYS)}
    ordered = angles.sort().values
    median = 0.5 * (ordered[(n - 1) // 2] + ordered[n // 2])
    out = {"mean": angles.mean(), "median": median}
    for key, th in zip(_KEYS, NORMAL_THRESHOLDS):
        out[key] = (angles < th).to(angles.dtype).mean() * 100.0
    return out


def normal_errors(pred: Tensor, gt: Tensor, mask: Tensor) -> dict[str, Tensor]:
    """Normal-estimation errors over all mask pixels of the batch (pooled, as in the paper's tables).

    Args:
        pred: predicted normals (B, 3, H, W).
        gt: ground-truth normals (B, 3, H, W).
        mask: (B, 1, H, W), pixels > 0.5 count.

    Returns:
        dict of 0-d tensors: ``mean``, ``median`` (degrees), ``pct_11_25``, ``pct_22_5``,
        ``pct_30`` (percent of pixels under 11.25°, 22.5°, 30°); NaN for an empty mask.

    Example:
        >>> n = torch.zeros(1, 3, 4, 4); n[:, 2] = -1
        >>> {k: float(v) for k, v in normal_errors(n, n, torch.ones(1, 1, 4, 4)).items()}
        {'mean': 0.0, 'median': 0.0, 'pct_11_25': 100.0, 'pct_22_5': 100.0, 'pct_30': 100.0}
    """
    return summarise_angles(normal_angles(pred, gt, mask))
