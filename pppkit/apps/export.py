"""What ``pppkit-export`` does: a checkpoint → ``pppnet.onnx`` / ``pppnet.pt2`` with a parity check."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from pppkit.inference.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.models import INPUT_NAMES, example_inputs, export_onnx, export_program, max_abs_differences, onnx_session

__all__ = ["EXPORT_FORMATS", "run_export"]

#: Graph formats ``pppkit-export`` writes: file name of each.
EXPORT_FORMATS: dict[str, str] = {"onnx": "pppnet.onnx", "pt2": "pppnet.pt2"}


def run_export(cfg: Mapping[str, Any], out_dir: str | Path) -> dict[str, Any]:
    """Export ``cfg.ckpt`` in ``cfg.formats`` into ``out_dir``; print and return one summary dict.

    With ``cfg.check`` each graph runs on ``cfg.check_batch`` example ROIs beside eager PyTorch
    and the summary holds the max abs difference of every output (``max_abs_diff``).
    """
    formats = [str(f) for f in cfg["formats"]]
    unknown = sorted(set(formats) - set(EXPORT_FORMATS))
    if unknown or not formats:
        raise ValueError(f"formats: expected a non-empty subset of {sorted(EXPORT_FORMATS)}, got {formats}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    net = net_from_checkpoint(load_checkpoint(cfg["ckpt"]), list(cfg.get("trust") or []), source=str(cfg["ckpt"]))
    check = example_inputs(net, batch=int(cfg.get("check_batch", 3)), seed=int(cfg.get("seed", 0)))
    summary: dict[str, Any] = {
        "checkpoint": str(cfg["ckpt"]),
        "inputs": list(INPUT_NAMES),
        "files": {},
        "max_abs_diff": {},
    }
    for fmt in formats:
        path = out_dir / EXPORT_FORMATS[fmt]
        if fmt == "onnx":
            export_onnx(net, path, opset=int(cfg.get("opset", 18)))
            if cfg.get("check", True):
                session = onnx_session(path)
                outputs = session.run(None, {k: v.numpy() for k, v in check.items()})
                summary["max_abs_diff"][fmt] = max_abs_differences(net, outputs, check)
        else:
            program = export_program(net)
            torch.export.save(program, path)
            if cfg.get("check", True):
                outputs = torch.export.load(path).module()(*(check[k] for k in INPUT_NAMES))
                summary["max_abs_diff"][fmt] = max_abs_differences(net, outputs, check)
        summary["files"][fmt] = str(path)
    print(json.dumps(summary))
    return summary
