"""Unit vectors along one dimension of a tensor (normal maps, viewing rays)."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["normalize_vectors"]


def normalize_vectors(x: Tensor, dim: int = 1, eps: float = 1e-12) -> Tensor:
    r"""Scale the vectors along ``dim`` to unit length: :math:`x / \max(\lVert x \rVert_2, \epsilon)`.

    The values of ``torch.nn.functional.normalize(x, dim=dim, eps=eps)`` (to float rounding), with
    the norm as the square root of a sum of squares: torch's CPU ``vector_norm`` over a dimension
    that is not the last (the channels of a ``(B, 3, H, W)`` map) is about 100 times slower than
    that sum. The sum is clamped at :math:`\epsilon^2` before the root, so a zero vector stays zero
    with a finite gradient. Half-precision inputs (bfloat16, float16) are normalised in float32
    and returned in their own dtype, as ``normalize`` returns them.

    Args:
        x: vectors along ``dim``, any shape :math:`(*, D, *)`.
        dim: the dimension holding the vectors' components.
        eps: least norm divided by (zero vectors give zero).

    Returns:
        Unit vectors of the shape of ``x``.

    Example:
        >>> normalize_vectors(torch.tensor([[[[3.0]], [[0.0]], [[4.0]]]]))[:, :, 0, 0]
        tensor([[0.6000, 0.0000, 0.8000]])
        >>> normalize_vectors(torch.zeros(1, 3, 1, 1)).flatten().tolist()
        [0.0, 0.0, 0.0]
    """
    if not isinstance(x, Tensor) or not x.is_floating_point():
        raise TypeError(f"x must be a floating-point Tensor, got {type(x).__name__}")
    wide = x.float() if x.dtype in (torch.float16, torch.bfloat16) else x
    squared = (wide * wide).sum(dim, keepdim=True)
    return (wide / squared.clamp_min(eps * eps).sqrt()).to(x.dtype)
