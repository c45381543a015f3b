"""Rigid transforms and pinhole projection of point sets: the one implementation the losses, metrics, PnP and pictures share."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["project_points", "transform_points"]


def transform_points(R: Tensor, t: Tensor | None, points: Tensor) -> Tensor:
    """``R x + t`` for every point.

    Args:
        R: :math:`(..., 3, 3)` rotations.
        t: :math:`(..., 3)` translations, or None (rotation only).
        points: :math:`(..., P, 3)` points.

    Returns:
        :math:`(..., P, 3)`.

    Example:
        >>> transform_points(torch.eye(3)[None], torch.tensor([[0.0, 0.0, 1.0]]), torch.zeros(1, 2, 3))[0, :, 2]
        tensor([1., 1.])
    """
    out = points @ R.transpose(-1, -2)
    return out if t is None else out + t.unsqueeze(-2)


def project_points(X: Tensor, K: Tensor, eps: float = 0.0) -> tuple[Tensor, Tensor]:
    """Pixels of camera-frame points and whether each lies in front of the camera (``z > eps``).

    Points at ``z <= eps`` have no valid projection: their pixels are computed with ``z = 1``
    (finite, to be masked by the caller with the returned flag).

    Args:
        X: :math:`(B, ..., 3)` camera-frame points.
        K: :math:`(B, 3, 3)` intrinsics.
        eps: smallest depth counted as in front.

    Returns:
        ``uv`` :math:`(B, ..., 2)` pixels and ``in_front`` :math:`(B, ...)` bool.

    Example:
        >>> K = torch.tensor([[[100.0, 0, 50], [0, 100.0, 50], [0, 0, 1]]])
        >>> uv, ok = project_points(torch.tensor([[[0.1, 0.0, 1.0], [0.0, 0.0, -1.0]]]), K)
        >>> uv[0, 0].tolist(), ok.tolist()
        ([60.0, 50.0], [[True, False]])
    """
    shape = X.shape
    uvw = X.reshape(shape[0], -1, 3) @ K.transpose(-1, -2)
    z = uvw[..., 2:]
    ok = z[..., 0] > eps
    uv = uvw[..., :2] / torch.where(ok.unsqueeze(-1), z, torch.ones_like(z))
    return uv.reshape(*shape[:-1], 2), ok.reshape(shape[:-1])
