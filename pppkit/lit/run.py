"""What the entry points do, as plain functions of a composed config (usable without ``hydra.main``)."""

from __future__ import annotations

import importlib.util
import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback, ModelCheckpoint
from omegaconf import DictConfig, OmegaConf, open_dict

from pppkit.lit.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.lit.curves import plot_learning_curve
from pppkit.lit.data import build_datamodule, ensure_dataset, object_info
from pppkit.lit.evaluation import EvalResult, evaluate
from pppkit.lit.module import PPPLitModule, plain
from pppkit.lit.provenance import (
    check_known_objects,
    data_record,
    describe_evaluation,
    describe_line,
    with_absolute_root,
)
from pppkit.lit.report import primary_score, write_report
from pppkit.models import compile_for_training

__all__ = [
    "EvalOutcome",
    "FinalCheckpoint",
    "LOGGER_REQUIREMENTS",
    "TrainOutcome",
    "build_callbacks",
    "build_logger",
    "data_config_from_run",
    "evaluate_net",
    "make_trainer",
    "run_eval",
    "run_render",
    "run_train",
    "selection_note",
]


@dataclass
class EvalOutcome:
    """Result of an evaluation run: the measurements, the report dict and the files written."""

    result: EvalResult
    report: dict[str, Any]
    score: float | None
    files: dict[str, Path] = field(default_factory=dict)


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
        callbacks=[*checkpoints, *build_callbacks(cfg.get("callbacks")), *callbacks],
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
    """Train PPP-Net as configured; then (``cfg.eval_after_fit``) evaluate the best checkpoint.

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
        datamodule = build_datamodule(cfg.data, cfg.model.in_size, cfg.model.out_size, cfg.seed)
    objects = object_info(datamodule)
    data = data_record(cfg.data, [str(o["name"]) for o in objects]) if from_config else None
    L.seed_everything(cfg.seed, workers=True, verbose=False)  # right before the init: the demo rebuilds it
    module = PPPLitModule(
        model=cfg.model,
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
    )
    ckpt = best or last
    metrics_csv = run_dir / "logs" / "metrics.csv"
    if trainer.is_global_zero and metrics_csv.is_file():
        plot_learning_curve(metrics_csv, run_dir / "learning_curve.png", val_key=f"val/{cfg.pnp.primary}/add_s@0.1d")
    if cfg.eval_after_fit and ckpt is not None and trainer.is_global_zero:
        loaded = load_checkpoint(ckpt)
        net = net_from_checkpoint(loaded)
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


def evaluate_net(
    net: torch.nn.Module,
    datamodule: Any,
    eval_cfg: Mapping[str, Any],
    pnp_cfg: Mapping[str, Any],
    out_dir: str | Path,
    *,
    objects: Sequence[Mapping[str, Any]] = (),
    meta: Mapping[str, Any] | None = None,
    device: str = "cpu",
    progress: bool = True,
    trained_on: Mapping[str, Any] | None = None,
) -> EvalOutcome:
    """Evaluate a network on the DataModule's test split; write report.md/json, BOP CSVs and pictures.

    Prints first what is evaluated (dataset path, split, ROI count, objects, the dataset's
    fingerprint and whether it is the training data's: :func:`~pppkit.lit.provenance.describe_line`)
    and records it in the report; refuses (``ValueError``) data holding objects that are not in
    ``objects`` (the model's; empty = unchecked). ``trained_on``: the checkpoint's data record.
    """
    out_dir = Path(out_dir)
    split = str(eval_cfg["split"])
    datamodule.setup("test" if split == "test" else "validate")
    loader = datamodule.test_dataloader() if split == "test" else datamodule.val_dataloader()
    dataset = getattr(loader, "dataset", None)
    max_samples = eval_cfg.get("max_samples")
    num_rois = len(dataset) if hasattr(dataset, "__len__") else 0
    facts = describe_evaluation(
        datamodule, dataset, split, num_rois if max_samples is None else min(num_rois, int(max_samples)), trained_on
    )
    check_known_objects(objects, facts["objects"], facts["dataset"])
    print(describe_line(facts), flush=True)
    names = {int(o["obj_id"]): str(o["name"]) for o in objects}
    result = evaluate(
        net,
        loader,
        out_dir,
        methods=tuple(pnp_cfg["methods"]),
        primary=str(pnp_cfg["primary"]),
        ransac=plain(pnp_cfg["ransac"]),
        object_names=names or None,
        device=device,
        max_samples=max_samples,
        overlays=int(eval_cfg.get("overlays", 8)),
        sheet=int(eval_cfg.get("sheet", 4)),
        bop_dataset=str(eval_cfg.get("bop_dataset", "sim")),
        split=split,
        progress=progress,
        total=len(loader) if hasattr(loader, "__len__") else None,
    )
    evaluated = {
        "dataset": facts["dataset"],
        "objects": ", ".join(o["name"] for o in facts["objects"]),
        "fingerprint": facts["fingerprint"],
        "fingerprint_vs_training": facts["fingerprint_vs_training"],
    }
    info = {
        "split": split,
        "num_rois": result.num_rois,
        "primary": str(pnp_cfg["primary"]),
        **evaluated,
        **plain(dict(meta or {})),
    }
    report, files = write_report(out_dir, result, info)
    return EvalOutcome(result, report, primary_score(report, str(pnp_cfg["primary"])), {**result.files, **files})


def _override_key(override: str) -> str:
    """The config key of a Hydra override string (``+data.x=1`` -> ``data.x``; ``data=layout`` -> ``data``)."""
    return override.lstrip("+~").split("=", 1)[0]


def data_config_from_run(
    cfg: DictConfig, overrides: Sequence[str], checkpoint: Mapping[str, Any] | None = None
) -> DictConfig:
    """The data config an evaluation of ``cfg.ckpt`` should use, given the command-line overrides.

    The training data with the ``data.*`` overrides applied on top: the data config stored in the
    checkpoint (``hyper_parameters["data"]["config"]``, root absolute), or for a checkpoint
    written before checkpoints carried it, the run's ``config.yaml`` (the parent of
    ``checkpoints/``). The composed ``cfg.data`` when ``data=...`` chose a data config or
    ``cfg.data_from_run`` is false.

    Args:
        cfg: a composed ``eval.yaml``.
        overrides: the command-line overrides.
        checkpoint: the loaded checkpoint (default: read ``cfg.ckpt``).

    Raises:
        ValueError: neither the checkpoint nor its run folder says what it was trained on (choose
            the data with ``data=...``).
    """
    keys = [_override_key(o) for o in overrides if not o.startswith("~")]
    if not cfg.get("data_from_run", True) or "data" in keys:
        return cfg.data
    ckpt = load_checkpoint(cfg.ckpt) if checkpoint is None else checkpoint
    record = ckpt.get("hyper_parameters", {}).get("data") or {}
    path = Path(str(cfg.ckpt)).resolve().parent.parent / "config.yaml"
    if record.get("config") is not None:
        data = OmegaConf.create(record["config"])
    elif path.is_file():
        run_cfg = OmegaConf.load(path)
        if "data" not in run_cfg:
            raise ValueError(f"{path}: no 'data' section (not a pppkit-train config?)")
        data = run_cfg.data
    else:
        raise ValueError(
            f"{cfg.ckpt}: the checkpoint does not record its training data (written by an older pppkit) and "
            f"there is no training config next to it ({path}). Choose the data to evaluate on: data=... "
            "(e.g. data=layout data.root=/path/to/data data.objects=[...]) or data_from_run=false with data.* overrides."
        )
    for key in keys:
        if key.startswith("data."):
            OmegaConf.update(data, key[len("data.") :], OmegaConf.select(cfg, key), force_add=True)
    return data


def run_eval(
    cfg: DictConfig, run_dir: str | Path, *, datamodule: Any = None, overrides: Sequence[str] | None = None
) -> EvalOutcome:
    """Evaluate ``cfg.ckpt`` on the test split of ``cfg.data`` (sizes from the checkpoint).

    ``overrides`` (the command line, as ``pppkit-eval`` passes them) switch the data config to the
    training data the checkpoint records (:func:`data_config_from_run`); without them ``cfg.data``
    is used as composed. A dataset rendered with other settings than that config asks for is
    refused (:func:`~pppkit.lit.data.ensure_dataset`), and so is data of objects the model does
    not know (:func:`evaluate_net`).
    """
    ckpt = load_checkpoint(cfg.ckpt)
    if overrides is not None:
        cfg = cfg.copy()
        with open_dict(cfg):
            cfg.data = data_config_from_run(cfg, overrides, ckpt)
    torch.manual_seed(cfg.seed)
    net = net_from_checkpoint(ckpt)
    hp = ckpt["hyper_parameters"]
    if datamodule is None:
        ensure_dataset(cfg.data)
        datamodule = build_datamodule(cfg.data, hp["model"]["in_size"], hp["model"]["out_size"], cfg.seed)
    meta = {
        "checkpoint": str(cfg.ckpt),
        "global_step": int(ckpt.get("global_step", -1)),
        "epoch": int(ckpt.get("epoch", -1)),
    }
    return evaluate_net(
        net,
        datamodule,
        cfg.eval,
        cfg.pnp,
        run_dir,
        objects=hp.get("objects", []),
        meta=meta,
        device=cfg.device,
        trained_on=hp.get("data"),
    )


def run_render(cfg: DictConfig) -> Path:
    """Render (or complete, it is resumable) the simulated dataset described by ``cfg.data``."""
    root = ensure_dataset(cfg.data, force=True)
    print(json.dumps({"dataset": str(root)}))
    return root
