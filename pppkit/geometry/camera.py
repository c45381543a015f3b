"""Closed-form camera algebra that exports to graphs (ONNX has no matrix inverse or solve)."""

from __future__ import annotations

import torch
from torch import Tensor

from pppkit._checks import check_floating, check_shape

__all__ = ["inverse_3x3"]


def inverse_3x3(M: Tensor) -> Tensor:
    r"""Inverse of 3×3 matrices by the adjugate: :math:`M^{-1} = \operatorname{adj}(M) / \det M`.

    With rows :math:`a, b, c` of :math:`M`, the columns of :math:`M^{-1}` are :math:`b \times c`,
    :math:`c \times a`, :math:`a \times b`, each divided by :math:`\det M = a \cdot (b \times c)`.
    Elementwise products only, so it traces into ``torch.export`` and ONNX graphs, where
    ``torch.linalg.inv`` / ``solve`` do not export. Meant for intrinsics (well conditioned,
    :math:`\det K = f_x f_y`); a singular matrix gives inf/NaN, as division by zero does.

    Args:
        M: matrices of shape :math:`(*, 3, 3)`.

    Returns:
        Inverses of shape :math:`(*, 3, 3)`, same dtype and device.

    Example:
        >>> K = torch.tensor([[500.0, 0.0, 320.0], [0.0, 400.0, 240.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
        >>> inverse_3x3(K)
        tensor([[ 0.0020,  0.0000, -0.6400],
                [ 0.0000,  0.0025, -0.6000],
                [ 0.0000,  0.0000,  1.0000]], dtype=torch.float64)
        >>> torch.allclose(inverse_3x3(K) @ K, torch.eye(3, dtype=torch.float64))
        True
    """
    check_shape(M, "M", (3, 3), leading=True)
    check_floating(M, "M")
    a, b, c = M.unbind(-2)

    def cross(u: Tensor, v: Tensor) -> Tensor:  # written out: linalg.cross lowers to gathers in ONNX
        u0, u1, u2 = u.unbind(-1)
        v0, v1, v2 = v.unbind(-1)
        return torch.stack((u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0), dim=-1)

    bc, ca, ab = cross(b, c), cross(c, a), cross(a, b)
    det = (a * bc).sum(-1)
    return torch.stack((bc, ca, ab), dim=-1) / det[..., None, None]
