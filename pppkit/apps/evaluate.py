"""``pppkit-eval`` as a plain function of a composed config: the checkpoint's model on its (or other) data."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf, open_dict

from pppkit.apps.data import build_datamodule, ensure_dataset
from pppkit.inference.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.reporting.evaluation import EvalOutcome, evaluate_net

__all__ = ["data_config_from_run", "run_eval"]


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
    refused (:func:`~pppkit.apps.data.ensure_dataset`), and so is data of objects the model does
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
