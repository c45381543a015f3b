"""Pose consistency of the predicted NOCS: the translation they give with the true rotation.

A NOCS head trained with a per-cell L1 regresses uncertain cells towards the mean, and a geometric
solver reads every error of the model points' spread as depth (a 10 % smaller spread, a 10 % closer
translation). A per-cell loss does not see that; this loss does. It fits the
translation to the predicted NOCS with the ground-truth rotation held fixed
(:func:`~pppkit.pnp.fit_translation`) and penalises its distance to the ground-truth translation,
so the maps are trained for what a PnP solver does with them.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from pppkit._checks import check_batch, check_shape
from pppkit.pnp import coverage_weights, dense_correspondences, fit_translation

__all__ = ["TranslationFitLoss", "translation_fit_loss"]


def translation_fit_loss(
    nocs_pred: Tensor,
    mask_gt: Tensor,
    extents: Tensor,
    R: Tensor,
    t: Tensor,
    K: Tensor,
    roi_center: Tensor,
    roi_size: Tensor,
    *,
    mask_threshold: float = 0.5,
    steps: int = 2,
    max_error: float = 1.0,
) -> Tensor:
    r"""Mean over ROIs of :math:`\|\hat t - t\| / \max e`, with :math:`\hat t` the translation that
    reprojects the predicted NOCS onto their cells under the true rotation ``R``.

    The cells with ground-truth coverage above ``mask_threshold`` count, each weighted by its
    coverage. ROIs where the fit fails (fewer than 2 such cells, a singular system or a solution
    behind the camera) or misses by ``max_error`` largest extents or more (NOCS far from the truth,
    early in training: the NOCS L1 trains those) are left out, and the loss is 0 when every ROI is.

    Args:
        nocs_pred: predicted NOCS of shape :math:`(B, 3, s, s)`.
        mask_gt: ground-truth mask or coverage of shape :math:`(B, 1, s, s)`.
        extents: object extents of shape :math:`(B, 3)` (metres).
        R: ground-truth egocentric rotations of shape :math:`(B, 3, 3)`.
        t: ground-truth translations of shape :math:`(B, 3)` (metres).
        K: full-image intrinsics of shape :math:`(B, 3, 3)`.
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        mask_threshold: least coverage of a cell that counts, in ``[0, 1)``.
        steps: Gauss–Newton steps of the fit (see :func:`~pppkit.pnp.fit_translation`).
        max_error: ROIs whose fit misses by this many largest extents or more are left out.

    Returns:
        scalar (units of the largest extent).

    Example:
        >>> from pppkit.geometry import render_box_nocs
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
        >>> R, t = torch.eye(3, dtype=torch.float64)[None], torch.tensor([[0.0, 0.0, 0.8]], dtype=torch.float64)
        >>> e, c, s = torch.tensor([[0.2, 0.1, 0.1]], dtype=torch.float64), t.new_tensor([[320.0, 240.0]]), t.new_tensor([200.0])
        >>> nocs, mask = render_box_nocs(R, t, e, K, c, s, 32)
        >>> float(translation_fit_loss(nocs, mask, e, R, t, K, c, s)) < 1e-9
        True
        >>> shrunk = 0.5 + 0.9 * (nocs - 0.5)        # model points 10 % too small: the fit moves closer
        >>> round(float(translation_fit_loss(shrunk, mask, e, R, t, K, c, s)), 2)
        0.4
    """
    check_shape(nocs_pred, "nocs_pred", ("B", 3, "s", "s"))
    size = nocs_pred.shape[-1]
    check_shape(mask_gt, "mask_gt", (nocs_pred.shape[0], 1, size, size))
    check_shape(t, "t", ("B", 3))
    check_batch({"nocs_pred": nocs_pred, "mask_gt": mask_gt, "R": R, "t": t, "K": K})
    points_3d, points_2d = dense_correspondences(nocs_pred, extents, roi_center, roi_size)
    weights = coverage_weights(mask_gt, mask_threshold).to(points_3d)
    scale = extents.to(points_3d).amax(dim=1)
    t = t.to(points_3d)
    with torch.no_grad():  # which ROIs the fit solves: only those enter the graph (a failed solve's backward is NaN)
        probe = fit_translation(R, points_3d, points_2d, K, weights, steps=steps)
        use = torch.isfinite(probe).all(1) & (torch.linalg.vector_norm(probe - t, dim=1) < max_error * scale)
    if not bool(use.any()):
        return nocs_pred.sum() * 0.0
    fitted = fit_translation(R[use], points_3d[use], points_2d[use], K[use], weights[use], steps=steps)
    return (torch.linalg.vector_norm(fitted - t[use], dim=1) / scale[use]).mean()


class TranslationFitLoss(nn.Module):
    """:func:`translation_fit_loss` on a batch, weighted: ``weight * L_tfit`` (``weight = 0``: off, the paper).

    Args:
        weight: weight of the term in the total loss.
        mask_threshold: least ground-truth coverage of a cell that counts.
        steps: Gauss–Newton steps of the fit.
        max_error: ROIs whose fit misses by this many largest extents or more are left out.

    Example:
        >>> TranslationFitLoss(weight=1.0)
        TranslationFitLoss(weight=1.0, mask_threshold=0.5, steps=2, max_error=1.0)
    """

    def __init__(
        self, weight: float = 0.0, mask_threshold: float = 0.5, steps: int = 2, max_error: float = 1.0
    ) -> None:
        super().__init__()
        if weight < 0:
            raise ValueError(f"weight must be >= 0, got {weight}")
        if not max_error > 0:
            raise ValueError(f"max_error must be > 0, got {max_error}")
        self.weight, self.mask_threshold, self.steps = float(weight), float(mask_threshold), int(steps)
        self.max_error = float(max_error)

    def forward(self, nocs_pred: Tensor, batch: dict[str, Tensor]) -> Tensor:
        """The unweighted term from a ROI batch's ``mask``, ``extents``, ``R``, ``t``, ``K``, ``roi_center``, ``roi_size``."""
        return translation_fit_loss(
            nocs_pred,
            batch["mask"],
            batch["extents"],
            batch["R"],
            batch["t"],
            batch["K"],
            batch["roi_center"],
            batch["roi_size"],
            mask_threshold=self.mask_threshold,
            steps=self.steps,
            max_error=self.max_error,
        )

    def extra_repr(self) -> str:
        return f"weight={self.weight}, mask_threshold={self.mask_threshold}, steps={self.steps}, max_error={self.max_error}"
