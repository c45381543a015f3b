"""Mask / NOCS / normals losses and GeometryLoss: hand values, empty masks, zero-length normals."""

import pytest
import torch
import torch.nn.functional as F

from pppkit.losses import GeometryLoss, mask_loss, nocs_loss, normals_loss


def _normals(v, h=2, w=2):
    return torch.tensor(v, dtype=torch.float64).view(1, 3, 1, 1).expand(1, 3, h, w).clone()


def test_mask_losses():
    logits = torch.tensor([[[[0.0, 2.0], [-1.0, 10.0]]]], dtype=torch.float64)
    gt = torch.tensor([[[[1.0, 0.0], [0.0, 1.0]]]], dtype=torch.float64)
    p = torch.sigmoid(logits)
    assert torch.isclose(mask_loss(logits, gt), (p - gt).abs().mean())
    assert torch.isclose(mask_loss(logits, gt, "bce"), F.binary_cross_entropy(p, gt))
    with pytest.raises(ValueError, match="kind"):
        mask_loss(logits, gt, "dice")
    with pytest.raises(ValueError, match="mask_gt"):
        mask_loss(logits, gt[:, :, :1])


def test_nocs_loss_normalised_by_mask_pixels():
    pred = torch.zeros(2, 3, 2, 2, dtype=torch.float64)
    gt = torch.zeros_like(pred)
    gt[0, :, 0, 0] = torch.tensor([0.1, 0.2, 0.3])  # |err|_1 = 0.6 at a mask pixel
    gt[1, :, 1, 1] = 1.0  # large error outside the mask: ignored
    mask = torch.zeros(2, 1, 2, 2, dtype=torch.float64)
    mask[0, 0, 0, 0] = mask[0, 0, 0, 1] = mask[1, 0, 0, 0] = 1
    assert torch.isclose(nocs_loss(pred, gt, mask), torch.tensor(0.6 / 3, dtype=torch.float64))


def test_normals_loss_values_and_scale_invariance():
    gt = _normals([0.0, 0.0, -1.0])
    m = torch.ones(1, 1, 2, 2, dtype=torch.float64)
    assert normals_loss(5 * gt, gt, m) == 0
    assert torch.isclose(normals_loss(-gt, gt, m), torch.tensor(2.0, dtype=torch.float64))
    assert torch.isclose(
        normals_loss(_normals([1.0, 0.0, -1.0]), gt, m), torch.tensor(1 - 2**-0.5, dtype=torch.float64)
    )


def test_zero_length_prediction_is_safe():
    gt = _normals([0.0, 0.0, -1.0])
    pred = torch.zeros_like(gt, requires_grad=True)
    loss = normals_loss(pred, gt, torch.ones(1, 1, 2, 2, dtype=torch.float64))
    loss.backward()
    assert loss == 1 and torch.isfinite(pred.grad).all()


def test_empty_masks_give_zero_not_nan():
    m = torch.zeros(2, 1, 4, 4)
    pred_n = torch.randn(2, 3, 4, 4, requires_grad=True)
    nocs = torch.rand(2, 3, 4, 4, requires_grad=True)
    total, terms = GeometryLoss()(
        torch.randn(2, 1, 4, 4), nocs, pred_n, m, torch.rand(2, 3, 4, 4), torch.randn(2, 3, 4, 4)
    )
    assert terms["nocs"] == 0 and terms["normals"] == 0 and torch.isfinite(total)
    total.backward()
    assert torch.isfinite(pred_n.grad).all() and torch.isfinite(nocs.grad).all()


def test_geometry_loss_weights_and_optional_normals():
    g = torch.Generator().manual_seed(1)
    logits, nocs_p, nocs_g = (
        torch.randn(2, 1, 8, 8, generator=g),
        torch.rand(2, 3, 8, 8, generator=g),
        torch.rand(2, 3, 8, 8, generator=g),
    )
    n_p, n_g = torch.randn(2, 3, 8, 8, generator=g), torch.randn(2, 3, 8, 8, generator=g)
    mask = (torch.rand(2, 1, 8, 8, generator=g) > 0.5).float()
    loss = GeometryLoss(w_mask=2.0, w_nocs=0.5, w_normals=3.0, mask_kind="bce")
    total, terms = loss(logits, nocs_p, n_p, mask, nocs_g, n_g)
    assert torch.isclose(total, 2.0 * terms["mask"] + 0.5 * terms["nocs"] + 3.0 * terms["normals"])
    assert torch.isclose(terms["normals"], normals_loss(n_p, n_g, mask))
    total_none, terms_none = loss(logits, nocs_p, None, mask, nocs_g, None)
    assert set(terms_none) == {"mask", "nocs"}
    assert torch.isclose(total_none, 2.0 * terms["mask"] + 0.5 * terms["nocs"])
    with pytest.raises(ValueError, match="normals_gt"):
        loss(logits, nocs_p, n_p, mask, nocs_g, None)
    with pytest.raises(ValueError, match="mask_kind"):
        GeometryLoss(mask_kind="focal")


def test_fractional_masks_weight_cells_by_coverage():
    # two cells: coverage 1/4 with NOCS error 2 (sum over channels), coverage 1 with error 0.5
    gt = torch.zeros(1, 3, 1, 2)
    pred = torch.zeros(1, 3, 1, 2)
    pred[0, :, 0, 0] = 2.0 / 3.0
    pred[0, :, 0, 1] = 0.5 / 3.0
    cover = torch.tensor([0.25, 1.0]).view(1, 1, 1, 2)
    assert float(nocs_loss(pred, gt, cover)) == pytest.approx((0.25 * 2.0 + 1.0 * 0.5) / 1.25)
    # a batch of slivers only (total coverage below one cell) keeps the weighted mean, not a share of it
    sliver = torch.tensor([0.1, 0.2]).view(1, 1, 1, 2)
    assert float(nocs_loss(pred, gt, sliver)) == pytest.approx((0.1 * 2.0 + 0.2 * 0.5) / 0.3)
    n_gt = torch.zeros(1, 3, 1, 2)
    n_gt[:, 2] = -1.0
    n_pred = n_gt.clone()
    n_pred[0, :, 0, 0] = torch.tensor([1.0, 0.0, 0.0])  # perpendicular on the 1/4 cell: 1 - cos = 1
    assert float(normals_loss(n_pred, n_gt, cover)) == pytest.approx(0.25 / 1.25)
    # the mask loss regresses the fraction: zero at sigmoid(logit) = coverage, for L1 and BCE alike
    logits = torch.logit(cover)
    assert float(mask_loss(logits, cover, "l1")) == pytest.approx(0.0, abs=1e-7)
    logits = logits.clone().requires_grad_(True)
    mask_loss(logits, cover, "bce").backward()
    assert logits.grad.abs().max() < 1e-6
