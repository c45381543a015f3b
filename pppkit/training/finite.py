"""A training guard: a non-finite loss or gradient stops training, naming the step and the batch's frames.

One NaN pixel in one sample makes the whole batch's outputs NaN (BatchNorm mixes the samples) and,
after one optimiser step, almost every parameter: without a check, training goes on silently with
a ruined model. :class:`FiniteGuard` checks the loss before the backward pass and the gradients'
total norm (one fused ``torch._foreach_norm``) before the optimiser step, and raises
:class:`FloatingPointError` naming the global step and the frames of the batch (``obj_id``,
``scene_id``, ``im_id``) before any parameter changes. Training with a loss scaler (fp16 AMP)
skips the gradient check: the scaler itself skips steps with inf gradients on purpose.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import lightning as L
import torch
from torch import Tensor

__all__ = ["FiniteGuard", "finite_guards", "frame_ids", "grad_norm"]

FRAME_KEYS = ("obj_id", "scene_id", "im_id")


def frame_ids(batch: Mapping[str, Any], limit: int = 16) -> str:
    """The batch's frames as ``obj_id/scene_id/im_id`` triples (the first ``limit``), e.g. ``'1/0/12, 1/0/40'``.

    Example:
        >>> frame_ids({"obj_id": torch.tensor([1, 5]), "scene_id": torch.tensor([0, 0]), "im_id": torch.tensor([12, 40])})
        'obj_id/scene_id/im_id 1/0/12, 5/0/40'
    """
    keys = [k for k in FRAME_KEYS if k in batch]
    if not keys:
        return "(the batch has no obj_id/scene_id/im_id keys)"
    cols = [torch.as_tensor(batch[k]).reshape(-1).tolist() for k in keys]
    rows = ["/".join(str(int(v)) for v in vals) for vals in zip(*cols, strict=True)]
    more = f" (and {len(rows) - limit} more)" if len(rows) > limit else ""
    return f"{'/'.join(keys)} {', '.join(rows[:limit])}{more}"


def grad_norm(module: torch.nn.Module) -> Tensor:
    """Total L2 norm of the module's gradients (one fused ``torch._foreach_norm``; 0 without gradients)."""
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    if not grads:
        return torch.zeros(())
    return torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))


class FiniteGuard(L.Callback):
    """Stop training at the first non-finite loss or gradient (``FloatingPointError``, naming the step and frames).

    Args:
        check_grads: also check the gradients' total norm before every optimiser step.
    """

    def __init__(self, check_grads: bool = True) -> None:
        self.check_grads = check_grads
        self._batch: Mapping[str, Any] = {}

    def on_train_batch_start(
        self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any, batch_idx: int
    ) -> None:
        self._batch = batch if isinstance(batch, Mapping) else {}

    def _fail(self, trainer: L.Trainer, what: str) -> None:
        raise FloatingPointError(
            f"{what} at step {trainer.global_step} (epoch {trainer.current_epoch}); the batch's frames: "
            f"{frame_ids(self._batch)}. Check these frames for NaN/inf pixels and the learning rate; "
            "this step changed no parameter, BatchNorm's running statistics aside (finite_check=false turns the check off)."
        )

    def on_before_backward(self, trainer: L.Trainer, pl_module: L.LightningModule, loss: Tensor) -> None:
        if not bool(torch.isfinite(loss.detach()).all()):
            self._fail(trainer, f"non-finite training loss ({loss.detach().float().reshape(-1)[0].item()})")

    def on_before_optimizer_step(self, trainer: L.Trainer, pl_module: L.LightningModule, optimizer: Any) -> None:
        if not self.check_grads or getattr(trainer.precision_plugin, "scaler", None) is not None:
            return
        norm = grad_norm(pl_module)
        if not bool(torch.isfinite(norm)):
            self._fail(trainer, f"non-finite gradient (total norm {norm.item()})")


def finite_guards(cfg: Mapping[str, Any]) -> list[L.Callback]:
    """``[FiniteGuard()]`` unless the run's config says ``finite_check: false`` (on by default)."""
    return [FiniteGuard()] if cfg.get("finite_check", True) else []
