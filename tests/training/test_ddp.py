"""Two-process DDP (ddp_spawn, gloo, CPU): training runs, validation metrics reduce over all ranks, the
epoch reaches the EpochSampler (slow tests: spawned processes take over 30 s here)."""

from __future__ import annotations

import lightning as L
import pytest
from lit_support import TINY, BoxDataModule, compose

from pppkit.apps.train import run_train
from pppkit.training.module import PPPLitModule


@pytest.mark.slow  # two spawned processes: over 30 s on 2 cores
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
    module = PPPLitModule.from_checkpoint(out.last_ckpt)
    single = L.Trainer(
        accelerator="cpu", devices=1, logger=False, enable_progress_bar=False, enable_checkpointing=False
    )
    single.validate(module, datamodule=BoxDataModule(train=8, val=6, test=2, batch_size=1), verbose=False)
    ref = {k: float(v) for k, v in single.callback_metrics.items() if k in ddp}
    assert ref.keys() == ddp.keys()
    for k in ddp:
        assert ddp[k] == pytest.approx(ref[k], rel=1e-4, abs=1e-5, nan_ok=True), k
    # the count of evaluated ROIs must be the whole validation set, not one rank's share
    assert ddp["val/patch/n"] == 6 and ddp["val/ransac/n"] == 6


@pytest.mark.slow  # two spawned processes: over 30 s on 2 cores
def test_ddp_spawn_forwards_the_epoch_to_the_epoch_sampler_on_resume(tmp_path):
    """Lightning's DistributedSamplerWrapper must forward set_epoch to PolarDataModule's EpochSampler: a run
    resumed at epoch 2 under 2-process ddp_spawn draws epoch 2's samples (a fresh sampler would draw epoch 0's)."""
    import json

    import torch
    from lit_support import EpochRecorder

    from pppkit.data import PolarDataModule

    def dm():
        return PolarDataModule(
            None,
            ["can"],
            roi={"in_size": 32, "out_size": 8},
            batch_size=1,
            num_workers=0,
            seed=5,
            train_length=4,
            val_length=2,
            camera={"scale": 0.15},
        )

    common = dict(
        limit_val_batches=0, logger=False, enable_progress_bar=False, enable_model_summary=False, accelerator="cpu"
    )
    first = L.Trainer(max_epochs=2, devices=1, default_root_dir=tmp_path / "first", **common)
    first.fit(EpochRecorder(str(tmp_path)), datamodule=dm())
    ckpt = tmp_path / "two.ckpt"
    first.save_checkpoint(ckpt)
    (tmp_path / "rank0.json").unlink()
    ddp = L.Trainer(max_epochs=3, devices=2, strategy="ddp_spawn", default_root_dir=tmp_path / "ddp", **common)
    ddp.fit(EpochRecorder(str(tmp_path)), datamodule=dm(), ckpt_path=ckpt)
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert [len(seen) for seen in ranks] == [2, 2]
    assert {e for seen in ranks for e, _, _ in seen} == {2}  # only the resumed epoch ran
    ids = [i for seen in ranks for _, i, _ in seen]
    assert sorted(ids) == [0, 1, 2, 3]  # the ranks share the epoch out: disjoint and complete
    reference = dm()
    reference.setup("fit")
    train = reference.datasets["train"]
    for _, im_id, center in (s for seen in ranks for s in seen):
        expected = train[(im_id, 2)]["roi_center"]  # the zoom-in of epoch 2, keyed by the sampler
        assert torch.equal(torch.tensor(center, dtype=expected.dtype), expected), im_id
        assert not torch.equal(train[(im_id, 0)]["roi_center"], expected)  # epoch 0 would have been visible
