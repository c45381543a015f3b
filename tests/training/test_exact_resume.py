"""Exact resume of the real stack: PPPLitModule + PolarDataModule + EpochSampler, N epochs straight vs N-1 + resume."""

from __future__ import annotations

import pytest
import torch
from lit_support import TINY, compose

from pppkit.apps.train import run_train
from pppkit.inference.checkpoint import load_checkpoint

# on-the-fly simulated can (seeded scenes), training augmentation on: order, zoom-in and photometric
# draws must all come back on resume; 4 samples / batch 2 = 2 steps per epoch
DATA = [
    "data=online",
    "data.objects=[can]",
    "data.camera={scale:0.15}",
    "data.train_length=4",
    "data.val_length=2",
    "data.test_length=2",
    "data.batch_size=2",
    "data.num_points=100",
    "data.augment={gain:[0.7,1.4],white_balance:0.1,prob:1.0}",
]


def _cfg(epochs: int, resume: str | None = None):
    return compose(
        "train",
        [
            *TINY,
            *DATA,
            f"trainer.max_epochs={epochs}",
            "trainer.max_steps=-1",
            "trainer.val_check_interval=null",
            "trainer.check_val_every_n_epoch=1",
            "trainer.limit_val_batches=1",
            "optim=adam",
            "optim.lr=1e-3",
            "scheduler=step",
            "scheduler.step_size=1",  # the learning rate changes every epoch: the scheduler must resume too
            "eval_after_fit=false",
            "checkpoint.monitor=val/loss",
            "checkpoint.mode=min",
            *([f"resume={resume}"] if resume else []),
        ],
    )


@pytest.mark.slow  # three fits of the tiny model on rendered scenes: ~40 s of CPU
def test_resumed_run_ends_on_the_same_weights_as_the_straight_run(tmp_path):
    straight = run_train(_cfg(3), tmp_path / "straight")
    first = run_train(_cfg(2), tmp_path / "first")
    resumed = run_train(_cfg(3, str(first.last_ckpt)), tmp_path / "resumed")
    assert (straight.global_step, first.global_step, resumed.global_step) == (6, 4, 6)
    a = load_checkpoint(straight.last_ckpt)["state_dict"]
    b = load_checkpoint(resumed.last_ckpt)["state_dict"]
    two = load_checkpoint(first.last_ckpt)["state_dict"]
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k  # bit-identical, BatchNorm statistics included
    assert any(not torch.equal(a[k], two[k]) for k in a)  # the third epoch did train
