"""Rotation parameterisations: continuous 6D (Zhou et al.) and allocentric <-> egocentric."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from pppkit._checks import check_floating, check_shape

__all__ = [
    "rot6d_to_matrix",
    "matrix_to_rot6d",
    "egocentric_to_allocentric",
    "allocentric_to_egocentric",
    "allocentric_correction",
]

_EPS = 1e-12


def _unit(v: Tensor) -> tuple[Tensor, Tensor]:
    """Return ``v / ‖v‖`` (finite for ``v = 0``) and ``‖v‖``."""
    norm = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
    return v / norm.clamp_min(_EPS), norm


def _any_perpendicular(b1: Tensor) -> Tensor:
    """A unit vector perpendicular to the unit vector ``b1`` (cross product with its least-aligned basis axis)."""
    axis = F.one_hot(b1.abs().argmin(dim=-1), 3).to(b1)
    return _unit(torch.linalg.cross(b1, axis, dim=-1))[0]


def rot6d_to_matrix(x: Tensor) -> Tensor:
    r"""Convert the continuous 6D rotation representation to a rotation matrix.

    ``x[..., 0:3]`` is the (unnormalised) first column and ``x[..., 3:6]`` the second column of ``R``;
    Gram–Schmidt on the columns gives :math:`b_1 = a_1/\|a_1\|`, :math:`b_2 \propto a_2 - (b_1\cdot a_2) b_1`,
    :math:`b_3 = b_1 \times b_2`. The projection is applied twice so that nearly parallel columns still give
    an orthonormal matrix. Degenerate inputs (a zero first column, or a second column parallel to the first
    within :math:`\sqrt{\epsilon}` of the dtype) fall back to a fixed perpendicular axis, so the output is
    always a rotation (det = +1).

    Args:
        x: 6D rotations of shape :math:`(*, 6)`.

    Returns:
        Rotation matrices of shape :math:`(*, 3, 3)`.

    Example:
        >>> rot6d_to_matrix(torch.tensor([2.0, 0.0, 0.0, 1.0, 3.0, 0.0]))
        tensor([[1., 0., 0.],
                [0., 1., 0.],
                [0., 0., 1.]])
    """
    check_floating(check_shape(x, "x", (6,), leading=True), "x")
    a1, a2 = x[..., 0:3], x[..., 3:6]
    b1, n1 = _unit(a1)
    b1 = torch.where(n1 > _EPS, b1, torch.zeros_like(b1) + b1.new_tensor([1.0, 0.0, 0.0]))
    perp = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2, n2 = _unit(perp)
    # "Twice is enough": a second projection removes the cancellation error of the first.
    b2 = _unit(b2 - (b1 * b2).sum(-1, keepdim=True) * b1)[0]
    # Columns parallel to within the dtype's precision have no reliable perpendicular part.
    parallel = n2 <= torch.finfo(x.dtype).eps ** 0.5 * torch.linalg.vector_norm(a2, dim=-1, keepdim=True)
    b2 = torch.where(parallel, _any_perpendicular(b1), b2)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack((b1, b2, b3), dim=-1)


def matrix_to_rot6d(R: Tensor) -> Tensor:
    """Convert rotation matrices to the 6D representation (first two columns, concatenated).

    Args:
        R: rotation matrices of shape :math:`(*, 3, 3)`.

    Returns:
        6D rotations of shape :math:`(*, 6)`: ``[R[..., :, 0], R[..., :, 1]]``.

    Example:
        >>> matrix_to_rot6d(torch.eye(3))
        tensor([1., 0., 0., 0., 1., 0.])
    """
    check_shape(R, "R", (3, 3), leading=True)
    return torch.cat((R[..., :, 0], R[..., :, 1]), dim=-1)


def allocentric_correction(t: Tensor) -> Tensor:
    r"""Rotation that takes the optical axis :math:`e_z = (0, 0, 1)` onto the object's ray :math:`t/\|t\|`.

    With :math:`b = t/\|t\|`, :math:`v = e_z \times b` and :math:`c = e_z \cdot b = b_z`, the rotation is
    :math:`R_c = I + [v]_\times + [v]_\times^2 / (1 + c)` (Rodrigues without acos or axis normalisation), so it
    is exactly the identity on the axis, smooth there and has finite gradients. It is undefined only for
    rays on the negative optical axis (:math:`c = -1`); there the denominator is clamped and the result
    is finite but not a rotation. Any :math:`t` with :math:`t_z > 0` is safe.

    Args:
        t: translations of shape :math:`(*, 3)` (only the direction matters).

    Returns:
        Rotations of shape :math:`(*, 3, 3)`.

    Example:
        >>> allocentric_correction(torch.tensor([0.0, 0.0, 2.0]))
        tensor([[1., 0., 0.],
                [0., 1., 0.],
                [0., 0., 1.]])
    """
    check_floating(check_shape(t, "t", (3,), leading=True), "t")
    b, _ = _unit(t)
    bx, by, bz = b.unbind(-1)
    zero = torch.zeros_like(bx)
    # v = e_z x b = (-b_y, b_x, 0)
    skew = torch.stack(
        (
            torch.stack((zero, zero, bx), dim=-1),
            torch.stack((zero, zero, by), dim=-1),
            torch.stack((-bx, -by, zero), dim=-1),
        ),
        dim=-2,
    )
    eye = torch.eye(3, dtype=t.dtype, device=t.device).expand_as(skew)
    scale = 1.0 / (1.0 + bz).clamp_min(1e-6)
    return eye + skew + (skew @ skew) * scale[..., None, None]


def egocentric_to_allocentric(R: Tensor, t: Tensor) -> Tensor:
    r"""Convert an egocentric (camera-frame) rotation to the allocentric one: :math:`R_{allo} = R_c^\top R`.

    The allocentric rotation is the object's appearance as if it sat on the optical axis: moving the
    object along its ray leaves it unchanged. :math:`R_c` is :func:`allocentric_correction` of ``t``.

    Args:
        R: egocentric rotations of shape :math:`(*, 3, 3)`.
        t: translations of shape :math:`(*, 3)` (metres, camera frame, :math:`t_z > 0`).

    Returns:
        Allocentric rotations of shape :math:`(*, 3, 3)`.

    Example:
        >>> R = egocentric_to_allocentric(torch.eye(3), torch.tensor([0.0, 0.0, 1.0]))
        >>> torch.allclose(R, torch.eye(3))
        True
    """
    check_shape(R, "R", (3, 3), leading=True)
    check_shape(t, "t", (3,), leading=True)
    if R.shape[:-2] != t.shape[:-1]:
        raise ValueError(f"R and t must share leading dims, got R {tuple(R.shape)} and t {tuple(t.shape)}")
    return allocentric_correction(t).transpose(-1, -2) @ R


def allocentric_to_egocentric(R_allo: Tensor, t: Tensor) -> Tensor:
    r"""Convert an allocentric rotation back to the egocentric one: :math:`R = R_c R_{allo}`.

    Inverse of :func:`egocentric_to_allocentric` for the same ``t``.

    Args:
        R_allo: allocentric rotations of shape :math:`(*, 3, 3)`.
        t: translations of shape :math:`(*, 3)` (metres, camera frame, :math:`t_z > 0`).

    Returns:
        Egocentric rotations of shape :math:`(*, 3, 3)`.

    Example:
        >>> t = torch.tensor([0.1, -0.2, 1.0], dtype=torch.float64)
        >>> R = allocentric_to_egocentric(torch.eye(3, dtype=torch.float64), t)
        >>> torch.allclose(R @ torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), t / t.norm())
        True
    """
    check_shape(R_allo, "R_allo", (3, 3), leading=True)
    check_shape(t, "t", (3,), leading=True)
    if R_allo.shape[:-2] != t.shape[:-1]:
        raise ValueError(
            f"R_allo and t must share leading dims, got R_allo {tuple(R_allo.shape)} and t {tuple(t.shape)}"
        )
    return allocentric_correction(t) @ R_allo
