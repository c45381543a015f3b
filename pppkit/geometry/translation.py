"""Scale-invariant translation estimation (SITE) of CDPN / GDR-Net."""

from __future__ import annotations

import torch
from torch import Tensor

from pppkit._checks import check_batch, check_positive_int, check_shape
from pppkit.geometry.camera import inverse_3x3

__all__ = ["site_encode", "site_decode"]


def _check_roi_args(K: Tensor, roi_center: Tensor, roi_size: Tensor, out_size: int) -> None:
    check_shape(K, "K", ("B", 3, 3))
    check_shape(roi_center, "roi_center", ("B", 2))
    check_shape(roi_size, "roi_size", ("B",))
    check_positive_int(out_size, "out_size")


def site_encode(t: Tensor, K: Tensor, roi_center: Tensor, roi_size: Tensor, out_size: int) -> Tensor:
    r"""Encode translations as SITE :math:`(\delta_x, \delta_y, \delta_z)` relative to a square ROI.

    With :math:`o = \pi(K t)` the projected object centre, :math:`c` the ROI centre, :math:`S` its side
    (pixels) and :math:`r = s_{out} / S` the zoom ratio:
    :math:`\delta_x = (o_x - c_x)/S`, :math:`\delta_y = (o_y - c_y)/S`, :math:`\delta_z = t_z / r`.

    Args:
        t: translations of shape :math:`(B, 3)` (metres, camera frame); every :math:`t_z` must be > 0.
        K: intrinsics of shape :math:`(B, 3, 3)`.
        roi_center: ROI centres (u, v) of shape :math:`(B, 2)` (image pixels).
        roi_size: ROI sides of shape :math:`(B,)` (image pixels).
        out_size: side of the output map the ratio refers to (64 in the paper).

    Returns:
        SITE of shape :math:`(B, 3)`.

    Raises:
        ValueError: on wrong shapes or if any :math:`t_z \le 0` (no projection exists).

    Example:
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]])
        >>> site_encode(torch.tensor([[0.0, 0.0, 1.0]]), K, torch.tensor([[300.0, 250.0]]), torch.tensor([128.0]), 64)
        tensor([[ 0.1562, -0.0781,  2.0000]])
    """
    check_shape(t, "t", ("B", 3))
    _check_roi_args(K, roi_center, roi_size, out_size)
    check_batch({"t": t, "K": K, "roi_center": roi_center, "roi_size": roi_size})
    if bool((t[:, 2] <= 0).any()):
        raise ValueError(f"t must have t_z > 0 for every element, got min t_z = {t[:, 2].min().item():.4g}")
    p = (K @ t[:, :, None])[:, :, 0]
    o = p[:, :2] / p[:, 2:3]
    side = roi_size[:, None]
    delta = (o - roi_center) / side
    ratio = out_size / roi_size
    return torch.cat((delta, (t[:, 2] / ratio)[:, None]), dim=1)


def site_decode(site: Tensor, K: Tensor, roi_center: Tensor, roi_size: Tensor, out_size: int) -> Tensor:
    r"""Decode SITE back to translations: :math:`o = c + S\,\delta_{xy}`, :math:`t_z = r\,\delta_z`,
    :math:`t = t_z K^{-1} (o_x, o_y, 1)^\top`.

    Exact inverse of :func:`site_encode`. It does not raise on :math:`\delta_z \le 0` (an untrained network
    may predict it): the decoded :math:`t_z` is then :math:`\le 0` as well.

    Args:
        site: SITE of shape :math:`(B, 3)`.
        K: intrinsics of shape :math:`(B, 3, 3)`.
        roi_center: ROI centres (u, v) of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        out_size: side of the output map the ratio refers to.

    Returns:
        Translations of shape :math:`(B, 3)` (metres).

    Example:
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]])
        >>> site = torch.tensor([[0.15625, -0.078125, 2.0]])
        >>> site_decode(site, K, torch.tensor([[300.0, 250.0]]), torch.tensor([128.0]), 64).round(decimals=6)
        tensor([[0., 0., 1.]])
    """
    check_shape(site, "site", ("B", 3))
    _check_roi_args(K, roi_center, roi_size, out_size)
    check_batch({"site": site, "K": K, "roi_center": roi_center, "roi_size": roi_size})
    o = roi_center + site[:, :2] * roi_size[:, None]
    t_z = site[:, 2] * (out_size / roi_size)
    o_h = torch.cat((o, torch.ones_like(o[:, :1])), dim=1)
    ray = (inverse_3x3(K) @ o_h[:, :, None])[:, :, 0]
    return ray * (t_z[:, None] / ray[:, 2:3])
