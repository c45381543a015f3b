"""Lightning Trainer assembly from a composed config: checkpoints, logger, callbacks."""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import lightning as L
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback, ModelCheckpoint
from omegaconf import DictConfig

from pppkit.config import plain
from pppkit.training.finite import finite_guards

__all__ = ["FinalCheckpoint", "LOGGER_REQUIREMENTS", "build_callbacks", "build_logger", "make_trainer"]


class FinalCheckpoint(Callback):
    """Write the final training state to ``path`` when fit ends (also when ``max_time`` or
    ``max_steps`` stopped it inside an epoch, where no epoch-end checkpoint was written)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.fast_dev_run and trainer.global_step > 0:
            trainer.save_checkpoint(self.path, weights_only=False)  # collective: every rank calls it, rank 0 writes


class _NoLitLoggerTip(logging.Filter):
    """Drops Lightning's advertisement for its cloud logger, printed at every Trainer start."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "litlogger" not in record.getMessage()


_LIGHTNING_INFO = logging.getLogger("lightning.pytorch.utilities.rank_zero")
_LIGHTNING_INFO.addFilter(_NoLitLoggerTip())


def make_trainer(
    cfg: DictConfig, run_dir: Path, callbacks: Sequence[Callback] = ()
) -> tuple[L.Trainer, ModelCheckpoint | None, ModelCheckpoint | None]:
    """Lightning Trainer from ``cfg.trainer`` with best/last checkpoints and the chosen logger.

    Returns ``(trainer, best, last)``: ``best`` keeps ``checkpoints/best.ckpt`` (top-k of
    ``cfg.checkpoint.monitor``; None when ``monitor`` is null), ``last`` rewrites
    ``checkpoints/last.ckpt`` at every training-epoch end (its own callback: Lightning's
    ``save_last`` only refreshes ``last`` when a top-k checkpoint was saved). The logger
    (``cfg.logger``) and extra callbacks (``cfg.callbacks``) are instantiated from their
    ``_target_`` configs (:func:`build_logger`, :func:`build_callbacks`).
    """
    ck = cfg.checkpoint
    if ck.monitor is not None and not str(ck.monitor).startswith("val/"):
        raise ValueError(
            f"checkpoint.monitor must be a validation figure (val/...), got {ck.monitor!r}: "
            "the checkpoint is chosen on the validation split, the test split is evaluated once after training"
        )
    common = dict(dirpath=run_dir / "checkpoints", auto_insert_metric_name=False, enable_version_counter=False)
    best = None
    if ck.monitor is not None:
        best = ModelCheckpoint(filename="best", monitor=ck.monitor, mode=ck.mode, save_top_k=ck.save_top_k, **common)
    last = None
    if ck.save_last:
        last = ModelCheckpoint(filename="last", monitor=None, save_top_k=1, save_on_train_epoch_end=True, **common)
    checkpoints: list[Callback] = [c for c in (best, last) if c is not None]
    if last is not None:
        checkpoints.append(FinalCheckpoint(run_dir / "checkpoints" / "last.ckpt"))
    trainer = L.Trainer(
        **plain(cfg.trainer),
        default_root_dir=str(run_dir),
        logger=build_logger(cfg.get("logger"), run_dir),
        callbacks=[*checkpoints, *finite_guards(cfg), *build_callbacks(cfg.get("callbacks")), *callbacks],
    )
    return trainer, best, last


#: Logger class name -> (module it needs, how to install it): a missing one fails before instantiation, by name.
LOGGER_REQUIREMENTS: dict[str, tuple[tuple[str, ...], str]] = {
    "TensorBoardLogger": (("tensorboard", "tensorboardX"), "pip install 'pppkit[tensorboard]'"),
    "MLFlowLogger": (("mlflow",), "pip install mlflow"),
    "WandbLogger": (("wandb",), "pip install wandb"),
}


def build_logger(logger_cfg: Mapping[str, Any] | None, run_dir: Path) -> Any:
    """A Lightning logger from its ``_target_`` config (``conf/logger``), writing under ``run_dir``.

    ``save_dir`` defaults to ``run_dir``; an empty or missing config (``logger=none``) gives no
    logger (``False``).

    Raises:
        ModuleNotFoundError: the logger's package is not installed (the message says what to install).
        ValueError: the config has no ``_target_``.
    """
    if not logger_cfg:
        return False
    if not isinstance(logger_cfg, Mapping):
        raise ValueError(
            f"logger: expected a logger config (choose one with logger=csv|tensorboard|mlflow|wandb|none), got {logger_cfg!r}"
        )
    if "_target_" not in logger_cfg:
        raise ValueError(
            f"logger: a logger config needs a _target_ (conf/logger/*.yaml), got keys {sorted(logger_cfg)}"
        )
    target = str(logger_cfg["_target_"])
    modules, remedy = LOGGER_REQUIREMENTS.get(target.rsplit(".", 1)[-1], ((), ""))
    if modules and not any(importlib.util.find_spec(m) is not None for m in modules):
        raise ModuleNotFoundError(f"logger {target} needs the {modules[0]!r} package, which is not installed: {remedy}")
    save_dir = logger_cfg.get("save_dir")
    return instantiate(logger_cfg, save_dir=str(run_dir if save_dir is None else save_dir))


def build_callbacks(callbacks_cfg: Mapping[str, Any] | None) -> list[Callback]:
    """Lightning callbacks from a mapping name -> ``_target_`` config (``conf/callbacks``); entries set to null are skipped.

    Example:
        >>> [type(c).__name__ for c in build_callbacks({"lr": {"_target_": "lightning.pytorch.callbacks.LearningRateMonitor"}})]
        ['LearningRateMonitor']
    """
    built: list[Callback] = []
    for name, spec in (callbacks_cfg or {}).items():
        if spec is None:
            continue
        if "_target_" not in spec:
            raise ValueError(f"callbacks.{name}: a callback config needs a _target_, got keys {sorted(spec)}")
        callback = instantiate(spec)
        if not isinstance(callback, Callback):
            raise TypeError(f"callbacks.{name}: {spec['_target_']} is not a Lightning Callback")
        built.append(callback)
    return built
