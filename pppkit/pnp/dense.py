"""Correspondences of dense NOCS predicted on an ROI grid: model points, their image pixels and the cells' weights."""

from __future__ import annotations

import torch
from torch import Tensor

from pppkit._checks import check_batch, check_shape
from pppkit.geometry import roi_pixel_grid

__all__ = ["coverage_weights", "dense_correspondences"]


def dense_correspondences(nocs: Tensor, extents: Tensor, roi_center: Tensor, roi_size: Tensor) -> tuple[Tensor, Tensor]:
    r"""One correspondence per ROI cell: the model point :math:`(\mathrm{nocs} - 0.5)\cdot e` and the
    image point of the cell centre mapped back into the full image (:func:`~pppkit.geometry.roi_pixel_grid`).

    Args:
        nocs: NOCS maps of shape :math:`(B, 3, s, s)` in [0, 1].
        extents: object extents of shape :math:`(B, 3)` (metres).
        roi_center: ROI centres of shape :math:`(B, 2)` (image pixels).
        roi_size: ROI sides of shape :math:`(B,)` (image pixels).

    Returns:
        Model points of shape :math:`(B, s^2, 3)` and pixels of shape :math:`(B, s^2, 2)`, cells in
        row-major order (as ``mask.flatten(1)``).

    Example:
        >>> nocs = torch.full((1, 3, 2, 2), 0.5)
        >>> X, x = dense_correspondences(nocs, torch.ones(1, 3), torch.tensor([[10.0, 20.0]]), torch.tensor([4.0]))
        >>> X.abs().max().item(), x[0, :2].tolist()
        (0.0, [[9.0, 19.0], [11.0, 19.0]])
    """
    check_shape(nocs, "nocs", ("B", 3, "s", "s"))
    size = nocs.shape[-1]
    if nocs.shape[-2] != size:
        raise ValueError(f"nocs must be square (B, 3, s, s), got {tuple(nocs.shape)}")
    check_shape(extents, "extents", ("B", 3))
    check_batch({"nocs": nocs, "extents": extents, "roi_center": roi_center, "roi_size": roi_size})
    points_3d = ((nocs - 0.5) * extents[:, :, None, None].to(nocs)).flatten(2).transpose(1, 2)
    points_2d = roi_pixel_grid(roi_center.to(nocs), roi_size.to(nocs), size).flatten(2).transpose(1, 2)
    return points_3d, points_2d


def coverage_weights(mask: Tensor, mask_threshold: float, name: str = "mask_threshold") -> Tensor:
    """Each cell's weight as a correspondence: its mask value (the coverage) where above ``mask_threshold``, else 0.

    Args:
        mask: mask probabilities (predicted coverage), coverage or {0, 1} of shape :math:`(B, 1, s, s)`.
        mask_threshold: least mask value of a cell that counts, in ``[0, 1)``.
        name: the threshold's name in the error message (a config key, e.g. ``pnp.ransac.mask_threshold``).

    Returns:
        Weights of shape :math:`(B, s^2)`, cells in row-major order (as :func:`dense_correspondences`).

    Raises:
        ValueError: if ``mask_threshold`` is outside ``[0, 1)``.

    Example:
        >>> coverage_weights(torch.tensor([[[[0.2, 0.6], [1.0, 0.5]]]]), 0.5)
        tensor([[0.0000, 0.6000, 1.0000, 0.0000]])
    """
    if not 0.0 <= mask_threshold < 1.0:
        raise ValueError(f"{name} must be in [0, 1), got {mask_threshold}")
    values = mask.flatten(1)
    return torch.where(values > mask_threshold, values, torch.zeros_like(values))
