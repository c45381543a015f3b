"""Two-process DDP (ddp_spawn, gloo, CPU): training runs and validation metrics reduce over all ranks."""

from __future__ import annotations

import lightning as L
import pytest

from lit_support import TINY, BoxDataModule, compose
from pppkit.lit.module import PPPLitModule
from pppkit.lit.run import run_train


def test_ddp_spawn_two_processes_reduce_validation_metrics(tmp_path):
    cfg = compose(
        "train",
        [
            "experiment=demo",
            *TINY,
            "trainer=ddp",
            "trainer.accelerator=cpu",
            "trainer.devices=2",
            "trainer.strategy=ddp_spawn",
            "trainer.sync_batchnorm=false",
            "trainer.max_epochs=1",
            "trainer.val_check_interval=null",
            "trainer.check_val_every_n_epoch=1",
            "trainer.limit_train_batches=1",
            "trainer.precision=32-true",
            "eval_after_fit=false",
            "checkpoint.monitor=val/loss",
            "checkpoint.mode=min",
        ],
    )
    # 6 validation ROIs, batch 1: rank 0 sees 3, rank 1 sees the other 3 (no padding duplicates)
    dm = BoxDataModule(train=8, val=6, test=2, batch_size=1)
    out = run_train(cfg, tmp_path, datamodule=dm)
    ddp = {k: float(v) for k, v in out.trainer_metrics.items() if k.startswith("val/") and k != "val/loss"}
    for key in ("val/patch/add_s@0.1d", "val/patch/re_mean", "val/ransac/n", "val/normals/mean"):
        assert key in ddp, sorted(ddp)

    # Single process, same weights (DDP training ended on rank 0's weights, loaded back here)
    module = PPPLitModule.load_from_checkpoint(out.last_ckpt, map_location="cpu", weights_only=True)
    single = L.Trainer(accelerator="cpu", devices=1, logger=False, enable_progress_bar=False, enable_checkpointing=False)
    single.validate(module, datamodule=BoxDataModule(train=8, val=6, test=2, batch_size=1), verbose=False)
    ref = {k: float(v) for k, v in single.callback_metrics.items() if k in ddp}
    assert ref.keys() == ddp.keys()
    for k in ddp:
        assert ddp[k] == pytest.approx(ref[k], rel=1e-4, abs=1e-5, nan_ok=True), k
    # the count of evaluated ROIs must be the whole validation set, not one rank's share
    assert ddp["val/patch/n"] == 6 and ddp["val/ransac/n"] == 6
