"""Training mechanics: every experiment config runs (fast_dev_run), exact resume, safe checkpoints."""

from __future__ import annotations

import copy
from pathlib import Path

import lightning as L
import pytest
import torch
from lit_support import TINY, BoxDataModule, compose

from pppkit.apps.train import run_train
from pppkit.inference.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.training.module import PPPLitModule

EXPERIMENTS = sorted(p.stem for p in (Path(__file__).parents[2] / "pppkit" / "conf" / "experiment").glob("*.yaml"))
EXPECTED_MODEL = {  # experiment -> (the composition's branches, whether it predicts normals)
    "demo": (["polar", "physical"], True),
    "paper": (["polar", "physical"], True),
    "ablation_rgb": (["rgb"], False),
    "ablation_polar_rgb": (["polar"], False),
    "ablation_polar_rgb_normals": (["polar"], True),
    "ablation_concat": (["joint"], True),
    "smoke": (["polar", "physical"], True),
}


def test_experiment_list_is_known():
    assert set(EXPERIMENTS) == set(EXPECTED_MODEL)


class _Capture(L.Callback):
    """Record the global step and optimizer state when fit starts and the weights when it ends."""

    def on_train_start(self, trainer, pl_module):
        self.start_step = trainer.global_step
        self.start_epoch = trainer.current_epoch
        self.start_weights = {k: v.detach().clone() for k, v in pl_module.state_dict().items()}
        # deep copy: the state tensors are updated in place by the following steps
        self.start_optimizer = copy.deepcopy(trainer.optimizers[0].state_dict())
        self.start_lr = trainer.optimizers[0].param_groups[0]["lr"]


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_fast_dev_run_each_experiment(experiment, tmp_path):
    cfg = compose("train", [f"experiment={experiment}", *TINY, "trainer.fast_dev_run=true", "eval_after_fit=false"])
    branches, normals = EXPECTED_MODEL[experiment]
    assert ([k for k, v in cfg.model.branches.items() if v], cfg.model.heads.normals) == (branches, normals)
    cap = _Capture()
    out = run_train(cfg, tmp_path, datamodule=BoxDataModule(train=4, val=4, test=4), callbacks=[cap])
    assert out.global_step == 1
    metrics = out.trainer_metrics
    assert torch.isfinite(metrics["train/loss"])
    for key in ("val/loss", "val/patch/add_s@0.1d", "val/ransac/add_s@0.1d"):
        assert key in metrics, sorted(metrics)
    assert ("val/normals/mean" in metrics) == normals
    # each loss term of the paper is logged
    for term in ("rot", "center", "z", "mask", "nocs"):
        assert f"train/{term}" in metrics, sorted(metrics)


def _train_cfg(epochs: int, resume: str | None = None):
    overrides = [
        "experiment=demo",
        *TINY,
        f"trainer.max_epochs={epochs}",
        "trainer.max_steps=-1",
        "trainer.val_check_interval=null",
        "trainer.check_val_every_n_epoch=1",
        "optim=adam",
        "scheduler=step",
        "optim.lr=1e-3",
        "scheduler.step_size=1",  # lr changes every epoch: the scheduler state must resume too
        "eval_after_fit=false",
        "checkpoint.monitor=val/loss",
        "checkpoint.mode=min",
    ]
    if resume is not None:
        overrides.append(f"resume={resume}")
    return compose("train", overrides)


@pytest.mark.slow  # two fits of the tiny model: over 30 s on 2 cores
def test_resume_continues_at_the_same_step_with_the_same_state(tmp_path):
    dm = lambda: BoxDataModule(train=8, val=4, test=4)  # noqa: E731  2 steps per epoch
    first = run_train(_train_cfg(2), tmp_path / "first", datamodule=dm())
    assert first.last_ckpt is not None and first.last_ckpt.is_file()
    ckpt = torch.load(first.last_ckpt, weights_only=True)  # safe loading works
    assert ckpt["global_step"] == 4

    resumed = _Capture()
    out = run_train(_train_cfg(3, str(first.last_ckpt)), tmp_path / "resumed", datamodule=dm(), callbacks=[resumed])
    assert resumed.start_step == 4 and resumed.start_epoch == 2 and out.global_step == 6
    for k, v in ckpt["state_dict"].items():  # weights restored exactly
        assert torch.equal(v, resumed.start_weights[k]), k
    # optimizer state restored exactly (Adam moments and step counts, lr after 2 decays)
    saved = ckpt["optimizer_states"][0]["state"]
    restored = resumed.start_optimizer["state"]
    assert saved.keys() == restored.keys()
    for k in saved:
        for name in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(saved[k][name], restored[k][name])
    assert resumed.start_lr == pytest.approx(1e-3 * 0.5**2)  # scheduler state too
    assert ckpt["lr_schedulers"][0]["last_epoch"] == 2


def test_checkpoint_is_plain_and_rebuilds_the_net(tmp_path):
    out = run_train(_train_cfg(1), tmp_path, datamodule=BoxDataModule(train=4, val=4, test=4))
    ckpt = load_checkpoint(out.last_ckpt)  # torch.load(weights_only=True) inside
    hp = ckpt["hyper_parameters"]
    assert hp["model"]["in_size"] == 64 and hp["model"]["_target_"] == "pppkit.models.PPPNet"
    assert hp["roi"] is None  # a DataModule of one's own without a RoiConfig: the Predictor then uses the defaults
    assert hp["optim"]["lr"] == 1e-3 and hp["scheduler"]["step_size"] == 1
    assert hp["objects"][0]["name"] == "box"
    net = net_from_checkpoint(ckpt)
    state = {k[4:]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    for k, v in net.state_dict().items():
        assert torch.equal(v, state[k])
    # the whole LightningModule back: the same weights and hyper-parameters
    module = PPPLitModule.from_checkpoint(out.last_ckpt)
    assert dict(module.hparams) == hp
    for k, v in module.state_dict().items():
        assert torch.equal(v, ckpt["state_dict"][k]), k


def test_trainer_start_prints_no_cloud_logger_tip(tmp_path, caplog):
    import logging

    import pppkit.training.trainer  # noqa: F401  installs the filter

    log = logging.getLogger("lightning.pytorch.utilities.rank_zero")
    log.addHandler(caplog.handler)
    try:
        with caplog.at_level(logging.INFO, logger=log.name):
            L.Trainer(logger=False, enable_progress_bar=False, accelerator="cpu", default_root_dir=tmp_path)
    finally:
        log.removeHandler(caplog.handler)
    messages = [r.getMessage() for r in caplog.records]
    assert not any("litlogger" in m for m in messages)
    assert any("GPU available" in m for m in messages)  # Lightning's other start-up lines still print
