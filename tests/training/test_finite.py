"""A non-finite loss or gradient stops training with a FloatingPointError naming the step and the frames."""

from __future__ import annotations

import lightning as L
import pytest
import torch
from lit_support import TINY, compose
from torch.utils.data import DataLoader, Dataset

from pppkit.training.finite import FiniteGuard, frame_ids, grad_norm
from pppkit.training.trainer import make_trainer


class _Frames(Dataset):
    """8 samples with frame ids; sample ``bad`` has NaN (or inf) pixels."""

    def __init__(self, bad: int | None = None, value: float = float("nan")):
        self.bad, self.value = bad, value

    def __len__(self) -> int:
        return 8

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        x = torch.full((4,), float(i + 1))
        if i == self.bad:
            x[:2] = self.value
        return {"x": x, "obj_id": torch.tensor(3), "scene_id": torch.tensor(0), "im_id": torch.tensor(10 + i)}


class _Net(L.LightningModule):
    """A linear model with BatchNorm (one bad sample spoils the whole batch, as in PPP-Net)."""

    def __init__(self, sqrt_loss: bool = False):
        super().__init__()
        self.lin, self.bn, self.sqrt_loss = torch.nn.Linear(4, 2), torch.nn.BatchNorm1d(2), sqrt_loss

    def training_step(self, batch, batch_idx):
        y = self.bn(self.lin(batch["x"]))
        if self.sqrt_loss:  # finite loss, NaN gradient: d sqrt(u)/du at u = 0 times 0
            return torch.sqrt(self.lin.weight.sum() * 0.0) + y.square().mean()
        return y.square().mean()

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def _fit(data: Dataset, net: _Net, guard: bool = True) -> None:
    trainer = L.Trainer(
        max_steps=4,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[FiniteGuard()] if guard else [],
    )
    trainer.fit(net, DataLoader(data, batch_size=4, shuffle=False))


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_bad_sample_stops_training_naming_the_step_and_frames_before_any_update(value):
    net = _Net()
    before = {k: v.detach().clone() for k, v in net.named_parameters()}
    with pytest.raises(
        FloatingPointError, match=r"non-finite training loss .* step 1 .*3/0/14, 3/0/15, 3/0/16, 3/0/17"
    ):
        _fit(_Frames(bad=5, value=value), net)
    # the first batch (frames 10-13) trained; the guard stopped before the bad batch's update
    # (BatchNorm's running statistics took the bad batch in during its forward pass)
    after = dict(net.named_parameters())
    assert all(torch.isfinite(after[k]).all() for k in before)
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_without_the_guard_the_same_sample_ruins_the_parameters_silently():
    net = _Net()
    _fit(_Frames(bad=5), net, guard=False)
    assert not torch.isfinite(net.lin.weight).all()


def test_a_non_finite_gradient_with_a_finite_loss_stops_training():
    with pytest.raises(FloatingPointError, match=r"non-finite gradient .* step 0 .*3/0/10"):
        _fit(_Frames(), _Net(sqrt_loss=True))


def test_clean_data_trains_to_the_end():
    net = _Net()
    _fit(_Frames(), net)
    assert torch.isfinite(net.lin.weight).all()


def test_grad_norm_is_the_total_l2_norm():
    net = torch.nn.Linear(3, 2)
    net.weight.grad = torch.full((2, 3), 2.0)
    net.bias.grad = torch.tensor([3.0, 4.0])
    assert grad_norm(net).item() == pytest.approx((6 * 4 + 9 + 16) ** 0.5)


def test_frame_ids_lists_the_first_frames():
    batch = {"obj_id": torch.arange(20), "scene_id": torch.zeros(20), "im_id": torch.arange(20) + 100}
    text = frame_ids(batch, limit=2)
    assert text == "obj_id/scene_id/im_id 0/0/100, 1/0/101 (and 18 more)"


@pytest.mark.parametrize("flag, expected", [([], True), (["finite_check=false"], False)])
def test_the_trainer_has_the_guard_unless_switched_off(tmp_path, flag, expected):
    trainer, _, _ = make_trainer(compose("train", [*TINY, *flag]), tmp_path)
    assert any(isinstance(c, FiniteGuard) for c in trainer.callbacks) is expected
