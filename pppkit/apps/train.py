"""``pppkit-train`` as a plain function of a composed config: build, fit, evaluate the chosen checkpoint."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback
from omegaconf import DictConfig, OmegaConf

from pppkit.apps.data import build_datamodule, ensure_dataset, object_info
from pppkit.config import config_differences, instantiate_config, plain
from pppkit.geometry import RoiConfig
from pppkit.inference.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.models import compile_for_training
from pppkit.reporting.curves import plot_learning_curve
from pppkit.reporting.evaluation import EvalOutcome, evaluate_net
from pppkit.reporting.provenance import data_record, with_absolute_root
from pppkit.training.module import PPPLitModule
from pppkit.training.trainer import make_trainer

__all__ = ["TrainOutcome", "check_same_model", "run_train", "selection_note"]


@dataclass
class TrainOutcome:
    """Result of a training run."""

    run_dir: Path
    best_ckpt: Path | None
    last_ckpt: Path | None
    best_score: float | None
    global_step: int
    trainer_metrics: dict[str, torch.Tensor] = field(default_factory=dict)
    eval: EvalOutcome | None = None
    monitor: str | None = None  # the validation figure that chose best_ckpt (best_score)


def _existing(path: str, fallback: Path) -> Path | None:
    if path and Path(path).is_file():
        return Path(path)
    return fallback if fallback.is_file() else None


def run_train(
    cfg: DictConfig,
    run_dir: str | Path,
    *,
    datamodule: L.LightningDataModule | None = None,
    callbacks: Sequence[Callback] = (),
) -> TrainOutcome:
    """Train the configured pose model (``cfg.model``, any ``_target_``); then (``cfg.eval_after_fit``) evaluate the best checkpoint.

    The model is instantiated from ``cfg.model`` right after seeding, and its resolved config is
    stored in the checkpoint beside the ROI geometry (``cfg.data.roi``). Resuming (``cfg.resume``)
    from a checkpoint of another model config fails with one line naming the differing keys.
    The body is one sequence (data, model, trainer, fit, the chosen checkpoint, its evaluation)
    read top to bottom; each step is a call, and splitting it would only pass the same locals around.

    Args:
        cfg: a composed ``train.yaml``.
        run_dir: output directory (checkpoints/, logs/, eval/).
        datamodule: use this DataModule instead of building one from ``cfg.data``.
        callbacks: extra Lightning callbacks.

    Returns:
        :class:`TrainOutcome`.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    cfg = with_absolute_root(cfg)  # config.yaml and the checkpoint name the data wherever eval runs from
    from_config = datamodule is None or _same_root(datamodule, cfg.data)
    if datamodule is None:
        ensure_dataset(cfg.data)
        datamodule = build_datamodule(cfg.data, cfg.seed)
    objects = object_info(datamodule)
    data = data_record(cfg.data, [str(o["name"]) for o in objects]) if from_config else None
    model_cfg = plain(cfg.model)
    if cfg.resume:
        check_same_model(load_checkpoint(cfg.resume), model_cfg, str(cfg.resume))
    L.seed_everything(cfg.seed, workers=True, verbose=False)  # right before the init: the demo rebuilds it
    module = PPPLitModule(
        model=instantiate_config(model_cfg),
        model_config=model_cfg,
        roi=None if getattr(datamodule, "roi", None) is None else RoiConfig.from_any(datamodule.roi).to_dict(),
        objects=objects,
        optim=cfg.optim,
        scheduler=cfg.scheduler,
        loss=cfg.loss,
        pnp=cfg.pnp,
        data=data,
        teacher=cfg.get("teacher"),
        lr_factors=cfg.get("lr_factors"),
    )
    if cfg.get("compile", False):  # in place: parameter names, checkpoints and the optimizer unchanged
        compile_for_training(module.net, module.pose_loss, module.geometry_loss)
    trainer, checkpoint, last_checkpoint = make_trainer(cfg, run_dir, callbacks)
    if trainer.is_global_zero:
        (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    trainer.fit(module, datamodule=datamodule, ckpt_path=cfg.resume)
    # Under ddp_spawn the callbacks of the main process never saw the saves: fall back to the files.
    best = _existing(checkpoint.best_model_path if checkpoint else "", run_dir / "checkpoints" / "best.ckpt")
    last = _existing(last_checkpoint.best_model_path if last_checkpoint else "", run_dir / "checkpoints" / "last.ckpt")
    score = checkpoint.best_model_score if checkpoint else None
    outcome = TrainOutcome(
        run_dir,
        best,
        last,
        None if score is None else float(score),
        trainer.global_step,
        dict(trainer.callback_metrics),
        monitor=cfg.checkpoint.monitor,
    )
    ckpt = best or last
    metrics_csv = run_dir / "logs" / "metrics.csv"
    if trainer.is_global_zero and metrics_csv.is_file():
        plot_learning_curve(metrics_csv, run_dir / "learning_curve.png", val_key=f"val/{cfg.pnp.primary}/add_s@0.1d")
    if cfg.eval_after_fit and ckpt is not None and trainer.is_global_zero:
        loaded = load_checkpoint(ckpt)
        net = net_from_checkpoint(loaded, model=instantiate_config(model_cfg), source=str(ckpt))
        meta = {
            "checkpoint": str(ckpt),
            "global_step": int(loaded.get("global_step", -1)),
            "checkpoint_selected_by": selection_note(cfg, ckpt == best, outcome.best_score),
        }
        outcome.eval = evaluate_net(
            net,
            datamodule,
            cfg.eval,
            cfg.pnp,
            run_dir / "eval",
            objects=module.hparams["objects"],
            meta=meta,
            trained_on=data,
        )
    return outcome


def check_same_model(ckpt: Mapping[str, Any], model_cfg: Mapping[str, Any], source: str) -> None:
    """Raise ``ValueError`` in one line naming the keys where a checkpoint's model config differs from the run's.

    Example:
        >>> check_same_model({"hyper_parameters": {"model": {"_target_": "a.B", "width": 32}}},
        ...                  {"_target_": "a.B", "width": 64}, "last.ckpt")
        Traceback (most recent call last):
        ...
        ValueError: last.ckpt: the checkpoint's model differs from this run's in model.width; resume with the model it was trained with (the run's config.yaml next to checkpoints/ names it)
    """
    stored = ckpt["hyper_parameters"].get("model")
    keys = ["model" if k == "(top level)" else f"model.{k}" for k in config_differences(stored, model_cfg)]
    if keys:
        shown = ", ".join(keys[:8]) + (f" and {len(keys) - 8} more" if len(keys) > 8 else "")
        raise ValueError(
            f"{source}: the checkpoint's model differs from this run's in {shown}; resume with the model it was "
            "trained with (the run's config.yaml next to checkpoints/ names it)"
        )


def _same_root(datamodule: Any, data_cfg: Mapping[str, Any]) -> bool:
    """Whether a DataModule given to :func:`run_train` reads the dataset ``data_cfg`` names (then the config describes it)."""
    root, cfg_root = getattr(datamodule, "root", None), data_cfg.get("root")
    return root is not None and cfg_root is not None and Path(str(root)).resolve() == Path(str(cfg_root)).resolve()


def selection_note(cfg: DictConfig, is_best: bool, score: float | None) -> str:
    """How the evaluated checkpoint was chosen, for the report (the split that chose it, or none).

    Example:
        >>> cfg = OmegaConf.create({"checkpoint": {"monitor": "val/patch/add_s@0.1d", "mode": "max"}, "data": {"val_split": "val"}})
        >>> selection_note(cfg, True, 0.5)
        "best val/patch/add_s@0.1d (max) on the 'val' split: 0.5000"
        >>> selection_note(cfg, False, None)
        'last training state (no validation monitor chose it)'
    """
    if not is_best:
        return "last training state (no validation monitor chose it)"
    split = cfg.data.get("val_split", "val")
    value = "n/a" if score is None else f"{score:.4f}"
    return f"best {cfg.checkpoint.monitor} ({cfg.checkpoint.mode}) on the {split!r} split: {value}"
