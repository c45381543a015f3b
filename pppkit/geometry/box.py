"""Analytic NOCS rendering of a box object: ideal inputs for testing and benchmarking PnP solvers."""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from kornia.geometry.camera import project_points
from kornia.geometry.conversions import axis_angle_to_rotation_matrix
from torch import Tensor

from pppkit._checks import check_batch, check_positive_int, check_shape
from pppkit.geometry.roi import bbox_to_roi, coordinate_map, dynamic_zoom_in, roi_pixel_grid

__all__ = ["render_box_nocs", "sample_box_views", "BoxViews"]


def render_box_nocs(
    R: Tensor, t: Tensor, extents: Tensor, K: Tensor, roi_center: Tensor, roi_size: Tensor, out_size: int
) -> tuple[Tensor, Tensor]:
    r"""Ray-cast the NOCS map and mask of a centred box on an ROI grid.

    Each ROI pixel's ray (through its centre in the original image, see :func:`roi_pixel_grid`) is
    intersected with the box :math:`|x_k| \le e_k / 2` in the model frame (slab method); the nearest hit in
    front of the camera gives NOCS :math:`x / e + 0.5`.

    Args:
        R: object-to-camera rotations of shape :math:`(B, 3, 3)`.
        t: translations of shape :math:`(B, 3)` (metres).
        extents: box sizes of shape :math:`(B, 3)` (metres).
        K: intrinsics of shape :math:`(B, 3, 3)`.
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        out_size: side ``s`` of the map.

    Returns:
        ``nocs`` of shape :math:`(B, 3, s, s)` in [0, 1] (0 off the object) and ``mask`` :math:`(B, 1, s, s)`
        in {0, 1}, both in the dtype of ``t``.

    Example:
        >>> K = torch.tensor([[[100.0, 0.0, 31.5], [0.0, 100.0, 31.5], [0.0, 0.0, 1.0]]])
        >>> nocs, mask = render_box_nocs(torch.eye(3)[None], torch.tensor([[0.0, 0.0, 1.0]]),
        ...     torch.tensor([[0.2, 0.2, 0.2]]), K, torch.tensor([[31.5, 31.5]]), torch.tensor([64.0]), 64)
        >>> int(mask.sum()), nocs[0, :, 32, 32].tolist()  # front face spans 20 px at depth 0.9
        (484, [0.5224999785423279, 0.5224999785423279, 0.0])
    """
    check_shape(R, "R", ("B", 3, 3))
    check_shape(t, "t", ("B", 3))
    check_shape(extents, "extents", ("B", 3))
    check_shape(K, "K", ("B", 3, 3))
    check_batch({"R": R, "t": t, "extents": extents, "K": K, "roi_center": roi_center})
    uv = roi_pixel_grid(roi_center, roi_size, out_size).flatten(2)  # (B, 2, s*s)
    pix = torch.cat((uv, torch.ones_like(uv[:, :1])), dim=1)
    rays = torch.linalg.solve(K, pix)  # camera-frame directions (B, 3, P)
    Rt = R.transpose(1, 2)
    origin = -(Rt @ t[:, :, None])  # camera centre in the model frame (B, 3, 1)
    direction = Rt @ rays
    # Replace exact zeros so the slab divisions give +-inf, never NaN.
    direction = torch.where(direction == 0, torch.full_like(direction, 1e-30), direction)
    half = 0.5 * extents[:, :, None]
    t1 = (-half - origin) / direction
    t2 = (half - origin) / direction
    near = torch.minimum(t1, t2).amax(dim=1)
    far = torch.maximum(t1, t2).amin(dim=1)
    hit = (near <= far) & (near > 0)
    point = origin + near[:, None, :] * direction
    nocs = (point / extents[:, :, None] + 0.5).clamp(0.0, 1.0)
    nocs = torch.where(hit[:, None, :], nocs, torch.zeros_like(nocs))
    shape = (t.shape[0], -1, out_size, out_size)
    return nocs.reshape(shape).to(t.dtype), hit[:, None].reshape(shape).to(t.dtype)


class BoxViews(NamedTuple):
    """Random views of a box object (see :func:`sample_box_views`); shapes for ``n`` views and map side ``s``."""

    R: Tensor  # (n, 3, 3) egocentric rotation
    t: Tensor  # (n, 3) translation (metres)
    K: Tensor  # (n, 3, 3)
    extents: Tensor  # (n, 3)
    roi_center: Tensor  # (n, 2)
    roi_size: Tensor  # (n,)
    nocs: Tensor  # (n, 3, s, s)
    mask: Tensor  # (n, 1, s, s)
    coords2d: Tensor  # (n, 2, s, s) absolute image-normalised coordinates


def sample_box_views(
    n: int,
    out_size: int,
    extents: Tensor,
    K: Tensor,
    image_size: tuple[int, int],
    *,
    max_angle_deg: float = 180.0,
    depth: tuple[float, float] = (0.5, 1.0),
    lateral: float = 0.15,
    padding: float = 1.5,
    zoom_in: bool = True,
    generator: torch.Generator | None = None,
) -> BoxViews:
    """Random poses of a box and their ideal NOCS / mask / coordinate maps on square ROIs.

    Rotations are uniform in axis with angle ``U(0, max_angle_deg)``; depths ``U(depth)`` and lateral
    offsets ``U(-lateral, lateral) · t_z``. The ROI is the projected box's tight box, through
    :func:`dynamic_zoom_in` (``zoom_in``) or :func:`bbox_to_roi`. Sampling runs on the CPU in the dtype
    of ``K``.

    Args:
        n: number of views.
        out_size: side of the maps.
        extents: box size of shape :math:`(3,)` (metres).
        K: intrinsics of shape :math:`(3, 3)`.
        image_size: ``(H, W)`` for the coordinate maps.
        max_angle_deg: largest rotation angle from the identity.
        depth: range of :math:`t_z` (metres).
        lateral: largest :math:`|t_x|, |t_y|` relative to :math:`t_z`.
        padding: ROI padding of :func:`bbox_to_roi`.
        zoom_in: jitter the ROI with :func:`dynamic_zoom_in`.
        generator: random generator.

    Returns:
        :class:`BoxViews`.

    Example:
        >>> K = torch.tensor([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
        >>> views = sample_box_views(4, 32, torch.tensor([0.2, 0.15, 0.1]), K, (480, 640),
        ...                          generator=torch.Generator().manual_seed(0))
        >>> views.nocs.shape, bool((views.mask.sum((1, 2, 3)) > 100).all())
        (torch.Size([4, 3, 32, 32]), True)
    """
    check_positive_int(n, "n")
    check_shape(extents, "extents", (3,))
    check_shape(K, "K", (3, 3))
    dtype = K.dtype
    axis = torch.nn.functional.normalize(torch.randn(n, 3, generator=generator, dtype=dtype), dim=1)
    angle = torch.rand(n, 1, generator=generator, dtype=dtype) * math.radians(max_angle_deg)
    R = axis_angle_to_rotation_matrix(axis * angle)
    z = depth[0] + (depth[1] - depth[0]) * torch.rand(n, generator=generator, dtype=dtype)
    xy = (2.0 * torch.rand(n, 2, generator=generator, dtype=dtype) - 1.0) * lateral * z[:, None]
    t = torch.cat((xy, z[:, None]), dim=1)
    Kb = K.expand(n, 3, 3).clone()
    ext = extents.to(dtype).expand(n, 3).clone()
    signs = torch.tensor([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=dtype)
    corners = project_points((0.5 * signs * ext[:1]) @ R.transpose(1, 2) + t[:, None], Kb[:, None])
    low, high = corners.amin(1), corners.amax(1)
    bbox = torch.cat((low, high - low), dim=1)
    if zoom_in:
        center, size = dynamic_zoom_in(bbox, padding=padding, generator=generator)
    else:
        center, size = bbox_to_roi(bbox, padding)
    nocs, mask = render_box_nocs(R, t, ext, Kb, center, size, out_size)
    coords = coordinate_map(center, size, out_size, image_size)
    return BoxViews(R, t, Kb, ext, center, size, nocs, mask, coords)
