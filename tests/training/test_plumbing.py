"""Hydra plumbing: loggers and callbacks as ``_target_`` config groups, instantiated by the trainer factory."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import lightning as L
import pytest
from lightning.pytorch.callbacks import EarlyStopping, LearningRateMonitor
from lit_support import TINY, BoxDataModule, compose

from pppkit.apps.train import run_train
from pppkit.inference.checkpoint import load_checkpoint
from pppkit.training.trainer import build_callbacks, build_logger

NO_LOGGER = [o for o in TINY if not o.startswith("logger=")]


def _two_steps(logger: str, callbacks: str):
    return compose(
        "train",
        [
            "experiment=demo",
            *NO_LOGGER,
            f"logger={logger}",
            f"callbacks={callbacks}",
            "trainer.max_epochs=1",
            "trainer.max_steps=-1",
            "trainer.val_check_interval=null",
            "trainer.check_val_every_n_epoch=1",
            "trainer.log_every_n_steps=1",
            "eval_after_fit=false",
        ],
    )


@pytest.mark.skipif(importlib.util.find_spec("tensorboard") is None, reason="needs the tensorboard extra")
def test_tensorboard_logger_trains_two_steps_and_writes_events(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = _two_steps("tensorboard", "default")
    out = run_train(cfg, tmp_path, datamodule=BoxDataModule(train=8, val=4, test=4))  # 2 steps of 4
    assert out.global_step == 2
    events = sorted((tmp_path / "logs").glob("events.out.tfevents.*"))
    assert events, sorted(p.name for p in tmp_path.rglob("*"))
    scalars = EventAccumulator(str(events[0])).Reload().Tags()["scalars"]
    assert "train/loss" in scalars and "val/loss" in scalars, scalars
    assert any(tag.startswith("lr-") for tag in scalars), scalars  # the lr_monitor callback of callbacks=default
    ckpt = load_checkpoint(out.last_ckpt)  # weights_only=True, with the callbacks' states inside
    assert any("EarlyStopping" in key for key in ckpt["callbacks"]), list(ckpt["callbacks"])


def test_callback_groups_compose_and_instantiate():
    cfg = _two_steps("none", "default")
    built = build_callbacks(cfg.callbacks)
    assert [type(c) for c in built] == [LearningRateMonitor, EarlyStopping]
    assert built[1].monitor == cfg.checkpoint.monitor and built[1].mode == "max"
    listed = build_callbacks(_two_steps("none", "[early_stopping,lr_monitor]").callbacks)
    assert sorted(type(c).__name__ for c in listed) == ["EarlyStopping", "LearningRateMonitor"]
    assert build_callbacks(_two_steps("none", "none").get("callbacks")) == []
    with pytest.raises(ValueError, match="callbacks.bad: a callback config needs a _target_"):
        build_callbacks({"bad": {"patience": 3}})
    with pytest.raises(TypeError, match="callbacks.lin: torch.nn.Linear is not a Lightning Callback"):
        build_callbacks({"lin": {"_target_": "torch.nn.Linear", "in_features": 1, "out_features": 1}})


def test_logger_group_instantiates_under_the_run_dir(tmp_path):
    csv = build_logger(_two_steps("csv", "none").logger, tmp_path)
    assert isinstance(csv, L.pytorch.loggers.CSVLogger) and Path(csv.log_dir) == tmp_path / "logs"
    assert build_logger(_two_steps("none", "none").get("logger"), tmp_path) is False
    with pytest.raises(ValueError, match="needs a _target_"):
        build_logger({"name": "logs"}, tmp_path)
    with pytest.raises(ValueError, match="expected a logger config"):
        build_logger("csv", tmp_path)  # the old string form


@pytest.mark.parametrize(
    ("logger", "package"), [("mlflow", "mlflow"), ("wandb", "wandb"), ("tensorboard", "tensorboard")]
)
def test_missing_logger_package_is_named(logger, package, tmp_path, monkeypatch):
    real = importlib.util.find_spec
    blocked = {"tensorboard", "tensorboardX"} if package == "tensorboard" else {package}
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name in blocked else real(name, *a))
    cfg = _two_steps(logger, "none")
    with pytest.raises(ModuleNotFoundError, match=rf"needs the '{package}' package.*pip install"):
        build_logger(cfg.logger, tmp_path)
