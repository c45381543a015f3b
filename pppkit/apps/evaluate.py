"""``pppkit-eval`` as a plain function of a composed config: the checkpoint's model on its (or other) data."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf, open_dict

from pppkit.apps.data import build_datamodule, ensure_dataset
from pppkit.config import plain
from pppkit.inference.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.reporting.evaluation import EvalOutcome, evaluate_net

__all__ = ["data_config_from_run", "evaluation_roi", "run_eval"]


def _override_key(override: str) -> str:
    """The config key of a Hydra override string (``+data.x=1`` -> ``data.x``; ``data=layout`` -> ``data``)."""
    return override.lstrip("+~").split("=", 1)[0]


def data_config_from_run(
    cfg: DictConfig, overrides: Sequence[str], checkpoint: Mapping[str, Any] | None = None
) -> DictConfig:
    """The data config an evaluation of ``cfg.ckpt`` should use, given the command-line overrides.

    The training data the checkpoint records (``hyper_parameters["data"]["config"]``, root
    absolute) with the ``data.*`` overrides applied on top; the composed ``cfg.data`` when
    ``data=...`` chose a data config or ``cfg.data_from_run`` is false.

    Args:
        cfg: a composed ``eval.yaml``.
        overrides: the command-line overrides.
        checkpoint: the loaded checkpoint (default: read ``cfg.ckpt``).

    Raises:
        ValueError: the checkpoint does not record what it was trained on (a model trained on a
            DataModule given in Python): choose the data with ``data=...``.
    """
    keys = [_override_key(o) for o in overrides if not o.startswith("~")]
    if not cfg.get("data_from_run", True) or "data" in keys:
        return cfg.data
    ckpt = load_checkpoint(cfg.ckpt) if checkpoint is None else checkpoint
    record = ckpt.get("hyper_parameters", {}).get("data") or {}
    if record.get("config") is None:
        raise ValueError(
            f"{cfg.ckpt}: the checkpoint does not record its training data (it was trained on a DataModule given "
            "in Python). Choose the data to evaluate on: data=... (e.g. data=layout data.root=/path/to/data "
            "data.objects=[...]) or data_from_run=false with data.* overrides."
        )
    data = OmegaConf.create(record["config"])
    for key in keys:
        if key.startswith("data."):
            OmegaConf.update(data, key[len("data.") :], OmegaConf.select(cfg, key), force_add=True)
    return data


def evaluation_roi(
    checkpoint: Mapping[str, Any], net: Any, cfg: DictConfig, overrides: Sequence[str]
) -> dict[str, Any]:
    """The ROI geometry of an evaluation: the checkpoint's, with the command line's ``data.roi.*`` on top.

    Raises:
        ValueError: an override changes ``in_size`` or ``out_size`` (the model's, not an evaluation choice).
    """
    roi = dict(checkpoint["hyper_parameters"].get("roi") or {"in_size": net.in_size, "out_size": net.out_size})
    for key in (_override_key(o) for o in overrides if not o.startswith("~")):
        if key.startswith("data.roi."):
            roi[key[len("data.roi.") :]] = plain(OmegaConf.select(cfg, key))
    if (roi["in_size"], roi["out_size"]) != (net.in_size, net.out_size):
        raise ValueError(
            f"data.roi: in_size/out_size {roi['in_size']}/{roi['out_size']} differ from the model's "
            f"{net.in_size}/{net.out_size}; they come from the checkpoint"
        )
    return roi


def run_eval(
    cfg: DictConfig, run_dir: str | Path, *, datamodule: Any = None, overrides: Sequence[str] | None = None
) -> EvalOutcome:
    """Evaluate ``cfg.ckpt`` on the test split of ``cfg.data``; the model and its ROI come from the checkpoint.

    The model is rebuilt from the checkpoint's config, trusting pppkit and ``cfg.trust``
    (:func:`~pppkit.inference.net_from_checkpoint`). ``overrides`` (the command line, as
    ``pppkit-eval`` passes them) switch the data config to the training data the checkpoint
    records (:func:`data_config_from_run`); without them ``cfg.data`` is used as composed. The ROIs
    are cut as the model was trained (:func:`evaluation_roi`). A dataset rendered with other
    settings than that config asks for is refused (:func:`~pppkit.apps.data.ensure_dataset`), and
    so is data of objects the model does not know (:func:`evaluate_net`).
    """
    ckpt = load_checkpoint(cfg.ckpt)
    torch.manual_seed(cfg.seed)
    net = net_from_checkpoint(ckpt, list(cfg.get("trust") or []), source=str(cfg.ckpt))
    cfg = cfg.copy()
    with open_dict(cfg):
        if overrides is not None:
            cfg.data = data_config_from_run(cfg, overrides, ckpt)
        cfg.data.roi = evaluation_roi(ckpt, net, cfg, overrides or [])
    hp = ckpt["hyper_parameters"]
    if datamodule is None:
        ensure_dataset(cfg.data)
        datamodule = build_datamodule(cfg.data, cfg.seed)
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
