"""Patch-PnP teacher curriculum: which samples, which pixels, and that training feeds them to Patch-PnP."""

from __future__ import annotations

import lightning as L
import pytest
import torch
from lit_support import TINY, BoxDataModule, compose

from pppkit.apps.train import run_train
from pppkit.models.decoder import GeometryMaps
from pppkit.training.teacher import teacher_fraction, teacher_maps, teacher_samples


def _maps_and_truth(B: int = 3, s: int = 4):
    g = torch.Generator().manual_seed(0)
    maps = GeometryMaps(
        torch.randn(B, 1, s, s, generator=g), torch.randn(B, 3, s, s, generator=g), torch.rand(B, 3, s, s, generator=g)
    )
    mask = (torch.rand(B, 1, s, s, generator=g) > 0.5).float()
    truth = {"mask": mask, "nocs": torch.rand(B, 3, s, s, generator=g), "normals": torch.randn(B, 3, s, s, generator=g)}
    return maps, truth


def test_teacher_maps_replace_only_masked_pixels_of_chosen_samples():
    maps, truth = _maps_and_truth()
    before = [t.clone() for t in maps]
    use = torch.tensor([True, False, True])
    out = teacher_maps(maps, truth, use)
    inside = (truth["mask"] > 0.5) & use.view(-1, 1, 1, 1)
    for name in ("nocs", "normals"):
        got, pred, gt = getattr(out, name), getattr(maps, name), truth[name]
        torch.testing.assert_close(got[inside.expand_as(got)], gt[inside.expand_as(gt)])
        torch.testing.assert_close(got[~inside.expand_as(got)], pred[~inside.expand_as(pred)])
    assert out.mask_logits is maps.mask_logits
    for a, b in zip(before, maps):  # inputs untouched
        torch.testing.assert_close(a, b)
    assert teacher_maps(maps._replace(normals=None), truth, use).normals is None


def test_teacher_fraction_and_samples():
    assert [teacher_fraction(s, 10) for s in (0, 5, 10, 20)] == [1.0, 0.5, 0.0, 0.0]
    with pytest.raises(ValueError, match="steps"):
        teacher_fraction(0, -1)
    torch.testing.assert_close(teacher_samples(64, 0.5, seed=3), teacher_samples(64, 0.5, seed=3))  # resumable
    assert 16 < int(teacher_samples(64, 0.5, seed=3).sum()) < 48
    with pytest.raises(ValueError, match="use"):
        teacher_maps(*_maps_and_truth(), torch.ones(2, dtype=torch.bool))


class _PnpInputs(L.Callback):
    """Records Patch-PnP's input and the batch of every training step."""

    def __init__(self) -> None:
        self.seen: list[tuple[int, torch.Tensor, dict]] = []

    def on_train_batch_start(self, trainer, module, batch, batch_idx):
        step = trainer.global_step
        self.handle = module.net.pnp.register_forward_pre_hook(
            lambda m, args: self.seen.append((step, args[0].detach().clone(), batch))
        )

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        self.handle.remove()


@pytest.mark.parametrize("steps", [0, 2])
def test_training_feeds_ground_truth_to_patch_pnp_during_the_teacher_steps(tmp_path, steps):
    cfg = compose(
        "train",
        [
            *TINY,
            f"teacher.steps={steps}",
            "trainer.max_steps=3",
            "trainer.max_epochs=10",
            "trainer.check_val_every_n_epoch=10",
            "eval_after_fit=false",
            "checkpoint.monitor=null",
        ],
    )
    rec = _PnpInputs()
    run_train(cfg, tmp_path, datamodule=BoxDataModule(train=8, val=4, test=4), callbacks=[rec])
    assert [step for step, _, _ in rec.seen] == [0, 1, 2]
    for step, x, batch in rec.seen:
        inside = (batch["mask"] > 0.5).expand(-1, 3, -1, -1)
        matches_truth = torch.allclose(x[:, :3][inside], batch["nocs"][inside]) and torch.allclose(
            x[:, 3:6][inside], batch["normals"][inside]
        )
        # step 0 of a teacher run: every sample (fraction 1); from step `steps` on and without teacher: none
        assert matches_truth == (steps > 0 and step == 0), step
