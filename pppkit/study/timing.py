"""Training wall time and throughput of a run, measured by a Lightning callback, summed over resumed segments."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback

__all__ = ["TrainTimer", "timing_summary"]


def _batch_size(batch: Any) -> int:
    """Samples in a training batch (the first tensor's leading size)."""
    values = batch.values() if isinstance(batch, Mapping) else batch if isinstance(batch, Sequence) else [batch]
    for value in values:
        if isinstance(value, torch.Tensor) and value.ndim > 0:
            return int(value.shape[0])
    raise ValueError(f"TrainTimer: no tensor in the training batch to count samples from ({type(batch).__name__})")


class TrainTimer(Callback):
    """Appends one segment per ``fit`` to a JSON list: steps, wall time, validation time, samples.

    A segment is written when training ends (rank zero); a run killed before that loses only
    its unfinished segment, and the resumed fit adds its own. ``samples`` counts training samples
    over all processes (per-process batch × world size).

    Args:
        path: the JSON file (a list of segments; created or extended).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._t0 = self._val_t0 = 0.0
        self._val_s = 0.0
        self._samples = 0
        self._step0 = 0

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._t0, self._val_s, self._samples, self._step0 = time.perf_counter(), 0.0, 0, int(trainer.global_step)

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any, batch_idx: int
    ) -> None:
        self._samples += _batch_size(batch) * int(trainer.world_size)

    def on_validation_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._val_t0 = time.perf_counter()

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.state.fn == "fit":  # validation inside fit (not a separate validate call)
            self._val_s += time.perf_counter() - self._val_t0

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        segments = json.loads(self.path.read_text(encoding="utf-8")) if self.path.is_file() else []
        segments.append(
            {
                "start_step": self._step0,
                "end_step": int(trainer.global_step),
                "wall_s": time.perf_counter() - self._t0,
                "val_s": self._val_s,
                "samples": self._samples,
                "world_size": int(trainer.world_size),
            }
        )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(segments, indent=2), encoding="utf-8")


def timing_summary(segments: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Totals of the timed segments: steps, wall and validation seconds, samples, training samples/s.

    ``samples_per_s`` is training samples over training time (wall minus validation). Steps done
    in a segment that was killed are not in any segment: ``steps`` then falls short of the final
    global step, and the throughput is that of the timed steps.

    Example:
        >>> timing_summary([{"start_step": 0, "end_step": 10, "wall_s": 12.0, "val_s": 2.0, "samples": 160}])
        {'steps': 10, 'wall_s': 12.0, 'val_s': 2.0, 'samples': 160, 'samples_per_s': 16.0, 'segments': 1}
    """
    steps = sum(int(s["end_step"]) - int(s["start_step"]) for s in segments)
    wall = sum(float(s["wall_s"]) for s in segments)
    val = sum(float(s["val_s"]) for s in segments)
    samples = sum(int(s["samples"]) for s in segments)
    train_s = wall - val
    return {
        "steps": steps,
        "wall_s": wall,
        "val_s": val,
        "samples": samples,
        "samples_per_s": samples / train_s if train_s > 0 else None,
        "segments": len(segments),
    }
