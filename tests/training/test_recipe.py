"""The training recipe: optimizer and schedule config groups, per-step schedules, checkpoint selection on validation."""

from __future__ import annotations

import math

import lightning as L
import pytest
import torch
from lit_support import TINY, BoxDataModule, compose

from pppkit.apps.compose import compose_model
from pppkit.apps.train import run_train
from pppkit.inference.checkpoint import load_checkpoint
from pppkit.models import PPPNet
from pppkit.training.module import PPPLitModule
from pppkit.training.schedules import build_optimizer, build_scheduler, cosine_factor, warmup_cosine
from pppkit.training.trainer import make_trainer


def test_cosine_factor_analytic_values():
    total, warm = 100, 10
    assert cosine_factor(0, total, warm) == pytest.approx(1 / 11)
    assert cosine_factor(9, total, warm) == pytest.approx(10 / 11)
    assert cosine_factor(10, total, warm) == pytest.approx(1.0)
    # half-way through the cosine part: (1 + cos(pi/2)) / 2
    assert cosine_factor(55, total, warm) == pytest.approx(0.5)
    assert cosine_factor(100, total, warm, min_factor=0.1) == pytest.approx(0.1)
    assert cosine_factor(500, total, warm, min_factor=0.1) == pytest.approx(0.1)  # stays at the floor
    # flat-then-cosine: the peak until 72 %, then decays
    assert cosine_factor(71, total, 0, flat_fraction=0.72) == 1.0
    assert cosine_factor(86, total, 0, flat_fraction=0.72) == pytest.approx(0.5 * (1 + math.cos(math.pi * 14 / 28)))
    factors = [cosine_factor(s, total, warm) for s in range(warm, total + 1)]
    assert all(a >= b for a, b in zip(factors, factors[1:]))  # monotone after the warm-up


@pytest.mark.parametrize(
    "bad", [dict(total_steps=0), dict(total_steps=10, warmup_steps=-1), dict(total_steps=10, min_factor=2.0)]
)
def test_warmup_cosine_rejects_bad_arguments(bad):
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    with pytest.raises(ValueError):
        warmup_cosine(opt, **bad)


def test_build_optimizer_and_scheduler_from_target_configs():
    params = [torch.nn.Parameter(torch.zeros(3))]
    opt = build_optimizer(
        {"_target_": "torch.optim.AdamW", "lr": 3e-3, "betas": [0.8, 0.9], "weight_decay": 0.05}, params
    )
    assert isinstance(opt, torch.optim.AdamW)
    assert opt.param_groups[0]["betas"] == (0.8, 0.9) and opt.param_groups[0]["weight_decay"] == 0.05
    # no _target_: the paper's Adam and StepLR (configs and checkpoints written before the groups)
    assert type(build_optimizer({"lr": 1e-4}, params)) is torch.optim.Adam
    sched = build_scheduler({"step_size": 50, "gamma": 0.5}, opt, 10)
    assert isinstance(sched["scheduler"], torch.optim.lr_scheduler.StepLR) and sched["interval"] == "epoch"
    with pytest.raises(ValueError, match="interval"):
        build_scheduler({"_target_": "pppkit.training.schedules.warmup_cosine", "interval": "batch"}, opt, 10)


def test_config_groups_compose_and_todays_recipe_is_one_override_away():
    paper = compose("train", [])
    assert paper.optim._target_ == "torch.optim.Adam" and paper.optim.lr == 1e-4
    assert paper.scheduler._target_ == "torch.optim.lr_scheduler.StepLR" and paper.scheduler.step_size == 50
    demo = compose("train", ["experiment=demo"])
    assert demo.optim._target_ == "torch.optim.AdamW" and demo.scheduler.interval == "step"
    back = compose("train", ["experiment=demo", "optim=adam", "scheduler=step"])
    assert back.optim._target_ == "torch.optim.Adam" and back.scheduler._target_.endswith("StepLR")
    flat = compose("train", ["scheduler=flat_cosine"])
    assert flat.scheduler.flat_fraction == pytest.approx(0.72)


class _LearningRates(L.Callback):
    def __init__(self) -> None:
        self.lrs: list[float] = []

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        self.lrs.append(trainer.optimizers[0].param_groups[0]["lr"])


def test_cosine_schedule_is_stepped_per_optimisation_step_over_the_whole_fit(tmp_path):
    steps, warm, lr = 6, 2, 1e-3
    cfg = compose(
        "train",
        [
            *TINY,
            "optim=adamw",
            f"optim.lr={lr}",
            "scheduler=cosine",
            f"scheduler.warmup_steps={warm}",
            "scheduler.min_factor=0.0",
            f"trainer.max_steps={steps}",
            "trainer.max_epochs=100",
            "trainer.check_val_every_n_epoch=100",
            "eval_after_fit=false",
            "checkpoint.monitor=null",
        ],
    )
    rec = _LearningRates()
    out = run_train(
        cfg, tmp_path, datamodule=BoxDataModule(train=8, val=4, test=4), callbacks=[rec]
    )  # 2 steps per epoch
    assert out.global_step == steps
    expected = [lr * cosine_factor(s, steps, warm) for s in range(steps)]
    assert rec.lrs == pytest.approx(expected, rel=1e-6)  # crosses epoch boundaries: stepped per step, not per epoch
    hp = load_checkpoint(out.last_ckpt)["hyper_parameters"]  # torch.load(weights_only=True)
    assert hp["optim"]["_target_"] == "torch.optim.AdamW" and hp["scheduler"]["interval"] == "step"


def test_module_defaults_do_not_leak_into_another_optimizer():
    module = PPPLitModule(model=_tiny_net(), optim={"_target_": "torch.optim.SGD", "lr": 0.1})
    assert module.hparams["optim"] == {"_target_": "torch.optim.SGD", "lr": 0.1}
    assert module.hparams["scheduler"]["_target_"].endswith("StepLR")  # the paper's schedule fills in
    assert isinstance(build_optimizer(module.hparams["optim"], module.parameters()), torch.optim.SGD)


@pytest.mark.parametrize("monitor", ["test/patch/add_s@0.1d", "train/loss"])
def test_checkpoint_monitor_must_be_a_validation_figure(tmp_path, monitor):
    cfg = compose("train", [*TINY, f"checkpoint.monitor={monitor}"])
    with pytest.raises(ValueError, match="validation"):
        make_trainer(cfg, tmp_path)


def test_default_monitor_names_a_validation_key_on_a_validation_split():
    for overrides in ([], ["experiment=demo"], ["data=layout", "data.root=/x"]):
        cfg = compose("train", overrides)
        assert cfg.checkpoint.monitor is None or cfg.checkpoint.monitor.startswith("val/")
        assert cfg.data.val_split != "test"


def test_lr_factors_make_parameter_groups_scheduled_like_the_rest():
    module = PPPLitModule(
        model=_tiny_net(), optim={"_target_": "torch.optim.AdamW", "lr": 2e-3}, lr_factors={"pnp": 0.25}
    )
    groups = module.parameter_groups()
    assert [g.get("lr") for g in groups] == [None, pytest.approx(5e-4)]
    pnp = {id(p) for p in module.net.pnp.parameters()}
    assert {id(p) for p in groups[1]["params"]} == pnp
    assert not pnp & {id(p) for p in groups[0]["params"]}
    assert sum(len(g["params"]) for g in groups) == len(list(module.parameters()))
    optimizer = build_optimizer(module.hparams["optim"], groups)
    build_scheduler(
        {"_target_": "pppkit.training.schedules.warmup_cosine", "warmup_steps": 4, "interval": "step"}, optimizer, 10
    )
    trunk, head = (g["lr"] for g in optimizer.param_groups)
    assert head == pytest.approx(0.25 * trunk)
    with pytest.raises(ValueError, match="lr_factors.*'patch'"):
        PPPLitModule(model=_tiny_net(), lr_factors={"patch": 0.5}).parameter_groups()


def _tiny_net() -> PPPNet:
    """PPP-Net at the tiny size with narrow encoders (ResNet-18 of width 16), decoder 16, Patch-PnP 16 / [32]."""
    sizes = ["model_size.encoder_width=16", "model_size.decoder_width=16", "model_size.pnp.hidden=16"]
    return compose_model(
        "pppnet", ["model/size=tiny", *sizes, "model_size.pnp.fc_dims=[32]", "model_size.pnp.num_groups=4"]
    )
