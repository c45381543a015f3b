"""Geometry losses on the output maps: mask (L1 or BCE), coverage-weighted NOCS L1 and normals 1 − cos.

The ground-truth mask may be fractional (each cell's covered area, :func:`~pppkit.geometry.crop_roi_coverage`):
the mask loss then regresses the fraction, and every NOCS / normals cell counts with its coverage
as weight; a {0, 1} mask gives the paper's masked means.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pppkit._checks import check_shape
from pppkit.geometry.vectors import normalize_vectors

__all__ = ["GeometryLoss", "mask_loss", "nocs_loss", "normals_loss"]


def _check_maps(channels: dict[str, tuple[Tensor, int]]) -> None:
    """Check ``(B, c, H, W)`` maps of one batch and size."""
    ref = None
    for name, (x, c) in channels.items():
        check_shape(x, name, ("B", c, "H", "W"))
        if ref is None:
            ref = (x.shape[0], *x.shape[2:])
        elif (x.shape[0], *x.shape[2:]) != ref:
            raise ValueError(f"{name}: expected batch and size {ref}, got {tuple(x.shape)}")


def mask_loss(mask_logits: Tensor, mask_gt: Tensor, kind: str = "l1") -> Tensor:
    r"""Mask loss: mean ``|σ(logits) − M|`` (``"l1"``, the paper's) or binary cross-entropy (``"bce"``).

    Args:
        mask_logits: predicted logits (B, 1, H, W).
        mask_gt: ground-truth mask (B, 1, H, W) in [0, 1]: {0, 1} or each cell's covered fraction
            (both losses are minimal at ``σ(logits) = M``, so the head learns the fraction).
        kind: ``"l1"`` or ``"bce"``.

    Returns:
        scalar, mean over all pixels.

    Example:
        >>> logits = torch.full((1, 1, 2, 2), 0.0)
        >>> float(mask_loss(logits, torch.ones(1, 1, 2, 2)))
        0.5
    """
    _check_maps({"mask_logits": (mask_logits, 1), "mask_gt": (mask_gt, 1)})
    if kind == "l1":
        return (torch.sigmoid(mask_logits) - mask_gt).abs().mean()
    if kind == "bce":
        return F.binary_cross_entropy_with_logits(mask_logits, mask_gt.to(mask_logits.dtype))
    raise ValueError(f"kind must be 'l1' or 'bce', got {kind!r}")


def _masked_mean(per_pixel: Tensor, mask: Tensor) -> Tensor:
    """Mean of ``per_pixel`` weighted by ``mask`` over the batch (0 when the mask is empty).

    The floor of the weight sum is tiny, not 1: a batch whose only cells are slivers (total
    coverage below one cell) still gets the weighted mean, not a fraction of it.
    """
    return (per_pixel * mask).sum() / mask.sum().clamp_min(1e-6)


def nocs_loss(nocs_pred: Tensor, nocs_gt: Tensor, mask_gt: Tensor) -> Tensor:
    r"""Masked NOCS L1: ``Σ M ‖x̂ − x‖₁ / Σ M`` over the batch (0 for an all-empty mask), each cell weighted by its coverage ``M``.

    Args:
        nocs_pred: predicted NOCS (B, 3, H, W).
        nocs_gt: ground-truth NOCS (B, 3, H, W).
        mask_gt: ground-truth visible mask or coverage (B, 1, H, W) in [0, 1], the cells' weights.

    Returns:
        scalar: mean L1 norm (sum over the 3 channels) per mask pixel.

    Example:
        >>> m = torch.zeros(1, 1, 2, 2); m[..., 0, 0] = 1
        >>> float(nocs_loss(torch.full((1, 3, 2, 2), 0.5), torch.zeros(1, 3, 2, 2), m))
        1.5
    """
    _check_maps({"nocs_pred": (nocs_pred, 3), "nocs_gt": (nocs_gt, 3), "mask_gt": (mask_gt, 1)})
    return _masked_mean((nocs_pred - nocs_gt).abs().sum(1, keepdim=True), mask_gt)


def normals_loss(normals_pred: Tensor, normals_gt: Tensor, mask_gt: Tensor, eps: float = 1e-8) -> Tensor:
    r"""Normals loss ``Σ M (1 − ⟨n̂/‖n̂‖, n/‖n‖⟩) / Σ M`` (0 for an all-empty mask), weighted by the coverage ``M``.

    Both maps are normalised (``x / max(‖x‖, eps)``): a zero-length prediction counts as
    ``cos = 0`` (loss 1) with finite gradients.

    Args:
        normals_pred: predicted normals (B, 3, H, W), any length.
        normals_gt: ground-truth normals (B, 3, H, W).
        mask_gt: ground-truth visible mask or coverage (B, 1, H, W) in [0, 1], the cells' weights.
        eps: length floor of the normalisation.

    Returns:
        scalar.

    Example:
        >>> gt = torch.zeros(1, 3, 1, 1); gt[:, 2] = -1
        >>> pred = torch.zeros(1, 3, 1, 1); pred[:, 0] = 2   # perpendicular, not unit
        >>> float(normals_loss(pred, gt, torch.ones(1, 1, 1, 1)))
        1.0
    """
    _check_maps({"normals_pred": (normals_pred, 3), "normals_gt": (normals_gt, 3), "mask_gt": (mask_gt, 1)})
    cos = (normalize_vectors(normals_pred, 1, eps) * normalize_vectors(normals_gt, 1, eps)).sum(1, keepdim=True)
    return _masked_mean(1.0 - cos, mask_gt)


class GeometryLoss(nn.Module):
    r"""``L_geo = w_mask L_mask + w_nocs L_xyz + w_normals L_normals`` (PPP-Net Eq. 5).

    Args:
        w_mask: weight of the mask loss.
        w_nocs: weight of the masked NOCS L1.
        w_normals: weight of the normals loss (skipped when ``normals_pred`` is ``None``).
        mask_kind: ``"l1"`` (paper) or ``"bce"``.

    Returns from ``forward``: ``(total scalar, dict)`` with unweighted terms ``"mask"``,
    ``"nocs"`` and, when normals are predicted, ``"normals"``. NOCS and normals use the
    ground-truth mask (or coverage) as cell weights.

    Example:
        >>> loss = GeometryLoss(mask_kind="bce")
        >>> m = torch.zeros(2, 1, 8, 8)                       # empty masks: terms are 0, not NaN
        >>> total, terms = loss(torch.full_like(m, -20.0), torch.rand(2, 3, 8, 8), None, m, torch.rand(2, 3, 8, 8), None)
        >>> sorted(terms), float(terms["nocs"])
        (['mask', 'nocs'], 0.0)
    """

    def __init__(self, w_mask: float = 1.0, w_nocs: float = 1.0, w_normals: float = 1.0, mask_kind: str = "l1") -> None:
        super().__init__()
        if mask_kind not in ("l1", "bce"):
            raise ValueError(f"mask_kind must be 'l1' or 'bce', got {mask_kind!r}")
        self.w_mask, self.w_nocs, self.w_normals = float(w_mask), float(w_nocs), float(w_normals)
        self.mask_kind = mask_kind

    def forward(
        self,
        mask_logits: Tensor,
        nocs_pred: Tensor,
        normals_pred: Tensor | None,
        mask_gt: Tensor,
        nocs_gt: Tensor,
        normals_gt: Tensor | None,
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Compute the weighted geometry loss; maps are (B, C, s, s) as in the individual losses."""
        terms = {
            "mask": mask_loss(mask_logits, mask_gt, self.mask_kind),
            "nocs": nocs_loss(nocs_pred, nocs_gt, mask_gt),
        }
        total = self.w_mask * terms["mask"] + self.w_nocs * terms["nocs"]
        if normals_pred is not None:
            if normals_gt is None:
                raise ValueError("normals_gt is None but normals_pred was given")
            terms["normals"] = normals_loss(normals_pred, normals_gt, mask_gt)
            total = total + self.w_normals * terms["normals"]
        return total, terms

    def extra_repr(self) -> str:
        return f"w_mask={self.w_mask}, w_nocs={self.w_nocs}, w_normals={self.w_normals}, mask_kind={self.mask_kind!r}"
