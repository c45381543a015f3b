import pytest
import torch
from lit_support import BoxDataModule, compose

from pppkit.config import instantiate_config
from pppkit.geometry import render_box_nocs
from pppkit.losses import TranslationFitLoss, translation_fit_loss
from pppkit.training import PPPLitModule

D = torch.float64


def _scene(off_axis: bool = True):
    K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=D)
    R = torch.tensor([[[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0], [0.48, 0.64, 0.6]]], dtype=D)
    t = torch.tensor([[0.12, -0.08, 0.8]] if off_axis else [[0.0, 0.0, 0.8]], dtype=D)
    e = torch.tensor([[0.2, 0.06, 0.03]], dtype=D)
    p = (K @ t[:, :, None])[:, :, 0]
    center, size = p[:, :2] / p[:, 2:], torch.tensor([220.0], dtype=D)
    nocs, mask = render_box_nocs(R, t, e, K, center, size, 32)
    return nocs, mask, e, R, t, K, center, size


@pytest.mark.parametrize("k", [0.9, 0.97, 1.05])
def test_scaled_nocs_scale_the_translation_exactly(k):
    # pi(k X + k t) = pi(X + t): model points scaled by k about the origin are reprojected by k t
    nocs, mask, e, R, t, K, center, size = _scene()
    assert float(translation_fit_loss(nocs, mask, e, R, t, K, center, size)) < 1e-9
    scaled = 0.5 + k * (nocs - 0.5)
    expected = abs(1.0 - k) * float(t.norm()) / float(e.max())
    assert float(translation_fit_loss(scaled, mask, e, R, t, K, center, size)) == pytest.approx(expected, rel=1e-6)


def test_the_true_rotation_matters_and_empty_rois_are_left_out():
    nocs, mask, e, R, t, K, center, size = _scene()
    c, s = 0.94, 0.342  # 20 degrees about the model's z axis
    wrong = R @ torch.tensor([[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]], dtype=D)
    assert float(translation_fit_loss(nocs, mask, e, wrong, t, K, center, size)) > 0.05
    two = [torch.cat((x, x)) for x in (nocs, mask, e, R, t, K, center, size)]
    two[1] = torch.cat((mask, torch.zeros_like(mask)))  # the second ROI has no covered cell
    scaled = torch.cat((0.5 + 0.9 * (nocs - 0.5), nocs)).requires_grad_(True)
    loss = translation_fit_loss(scaled, *two[1:])
    assert float(loss) == pytest.approx(0.1 * float(t.norm()) / float(e.max()), rel=1e-6)
    loss.backward()
    assert torch.isfinite(scaled.grad).all() and scaled.grad[1].abs().max() == 0
    none = translation_fit_loss(nocs, torch.zeros_like(mask), e, R, t, K, center, size)
    assert float(none) == 0.0


def test_failed_and_far_fits_are_left_out_with_finite_gradients():
    # k = -1 reflects the model points: the fit is -t, behind the camera; k = 0.2 misses by 3 extents
    nocs, mask, e, R, t, K, center, size = _scene()
    good = 0.5 + 0.9 * (nocs - 0.5)
    for bad_k in (-1.0, 0.2):
        maps = torch.cat((good, 0.5 + bad_k * (nocs - 0.5))).requires_grad_(True)
        rest = [torch.cat((x, x)) for x in (mask, e, R, t, K, center, size)]
        loss = translation_fit_loss(maps, *rest)
        assert float(loss) == pytest.approx(0.1 * float(t.norm()) / float(e.max()), rel=1e-6)
        loss.backward()
        assert torch.isfinite(maps.grad).all() and maps.grad[1].abs().max() == 0 and maps.grad[0].abs().max() > 0
    far = translation_fit_loss(0.5 + 0.2 * (nocs - 0.5), mask, e, R, t, K, center, size, max_error=4.0)
    assert float(far) == pytest.approx(0.8 * float(t.norm()) / float(e.max()), rel=1e-6)


def test_translation_fit_loss_gradcheck():
    nocs, mask, e, R, t, K, center, size = _scene()
    cut = 0.5 + 0.95 * (nocs - 0.5)
    assert torch.autograd.gradcheck(
        lambda x: translation_fit_loss(x, mask, e, R, t, K, center, size), (cut.requires_grad_(True),), fast_mode=True
    )


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="weight must be >= 0"):
        TranslationFitLoss(weight=-1.0)
    with pytest.raises(ValueError, match="max_error"):
        TranslationFitLoss(max_error=0.0)
    nocs, mask, e, R, t, K, center, size = _scene()
    with pytest.raises(ValueError, match="mask_threshold"):
        translation_fit_loss(nocs, mask, e, R, t, K, center, size, mask_threshold=1.0)
    with pytest.raises(ValueError, match="mask_gt"):
        translation_fit_loss(nocs, mask[..., :16], e, R, t, K, center, size)


def test_the_training_loss_has_the_term_only_when_weighted():
    dm = BoxDataModule(train=4, val=2, test=2)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    net = instantiate_config(compose("train", ["model/size=tiny"]).model)
    off = PPPLitModule(net)
    on = PPPLitModule(net, loss={"translation_fit": {"weight": 2.0}})
    # an untrained net's NOCS miss by more than max_error everywhere: give it shrunk true NOCS
    out = net(batch)._replace(nocs=0.5 + 0.9 * (batch["nocs"] - 0.5))
    total_off, terms_off = off.compute_loss(out, batch)
    total_on, terms_on = on.compute_loss(out, batch)
    assert "t_fit" not in terms_off and float(terms_on["t_fit"]) > 0
    assert float(total_on - total_off) == pytest.approx(2.0 * float(terms_on["t_fit"]), rel=1e-5)
