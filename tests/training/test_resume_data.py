"""A resumed Lightning run sees the same batches (order and augmentation) as an uninterrupted one."""

import lightning as L
import torch

from pppkit.data import PolarDataModule


class _Recorder(L.LightningModule):
    """Linear probe that records, per epoch, the image ids and ROI centres it trained on."""

    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))
        self.seen = {}

    def training_step(self, batch, _):
        self.seen.setdefault(self.current_epoch, []).append((batch["im_id"].tolist(), batch["roi_center"].clone()))
        return (self.w - batch["quad"].mean()) ** 2

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def _dm():
    return PolarDataModule(
        None,
        ["knife"],
        roi={"in_size": 32, "out_size": 8},
        batch_size=2,
        num_workers=0,
        seed=7,
        train_length=4,
        val_length=2,
        camera={"scale": 0.15},
    )


def _trainer(epochs, root):
    return L.Trainer(
        max_epochs=epochs,
        limit_val_batches=0,
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=root,
        accelerator="cpu",
        devices=1,
    )


def test_resume_sees_the_same_batches(tmp_path):
    straight = _Recorder()
    _trainer(3, tmp_path / "a").fit(straight, datamodule=_dm())
    first = _Recorder()
    t = _trainer(2, tmp_path / "b")
    t.fit(first, datamodule=_dm())
    ckpt = tmp_path / "two.ckpt"
    t.save_checkpoint(ckpt)
    resumed = _Recorder()
    _trainer(3, tmp_path / "c").fit(resumed, datamodule=_dm(), ckpt_path=ckpt)
    assert list(resumed.seen) == [2]
    for (ids_a, c_a), (ids_b, c_b) in zip(straight.seen[2], resumed.seen[2], strict=True):
        assert ids_a == ids_b and torch.equal(c_a, c_b)
    assert torch.equal(straight.w, resumed.w)  # same data, same optimisation
    assert straight.seen[1][0][1].tolist() != straight.seen[2][0][1].tolist()  # epochs differ
