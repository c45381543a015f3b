"""Optimizers and learning-rate schedules from ``_target_`` configs (``conf/optim``, ``conf/scheduler``).

A config names its class or factory with ``_target_`` (Hydra's convention) and gives its keyword
arguments; :func:`build_optimizer` and :func:`build_scheduler` instantiate them. Schedules that
need the length of the run receive ``total_steps`` (optimisation steps of the whole fit) when the
factory accepts it. The Lightning keys ``interval`` (``"step"`` | ``"epoch"``) and ``frequency``
are read here and not passed on.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Iterable, Mapping
from typing import Any

import torch
from hydra.utils import get_object
from torch.optim.lr_scheduler import LambdaLR, LRScheduler

__all__ = [
    "DEFAULT_OPTIMIZER",
    "DEFAULT_SCHEDULER",
    "build_optimizer",
    "build_scheduler",
    "cosine_factor",
    "warmup_cosine",
]

#: Used when a config has no ``_target_`` (configs and checkpoints written before the config groups).
DEFAULT_OPTIMIZER = "torch.optim.Adam"
DEFAULT_SCHEDULER = "torch.optim.lr_scheduler.StepLR"
_LIGHTNING_KEYS = ("interval", "frequency")


def _kwargs(cfg: Mapping[str, Any], default_target: str) -> tuple[Any, dict[str, Any]]:
    kwargs = {k: v for k, v in cfg.items() if k not in ("_target_", *_LIGHTNING_KEYS)}
    target = get_object(str(cfg.get("_target_") or default_target))
    if not callable(target):
        raise TypeError(f"_target_ {cfg.get('_target_')!r} is not a class or function")
    return target, kwargs


def build_optimizer(cfg: Mapping[str, Any], params: Iterable[torch.nn.Parameter]) -> torch.optim.Optimizer:
    """The optimizer of ``cfg`` (``_target_`` + keyword arguments) over ``params``.

    Lists become tuples (``betas: [0.9, 0.999]``).

    Example:
        >>> p = [torch.nn.Parameter(torch.zeros(2))]
        >>> type(build_optimizer({"_target_": "torch.optim.AdamW", "lr": 1e-3, "betas": [0.9, 0.99]}, p)).__name__
        'AdamW'
    """
    target, kwargs = _kwargs(cfg, DEFAULT_OPTIMIZER)
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}
    return target(params, **kwargs)


def build_scheduler(cfg: Mapping[str, Any], optimizer: torch.optim.Optimizer, total_steps: int) -> dict[str, Any]:
    """Lightning's ``lr_scheduler`` dict for the schedule of ``cfg``.

    Args:
        cfg: ``_target_``, keyword arguments, and ``interval`` (``"epoch"`` default, or ``"step"``).
        optimizer: the optimizer to schedule.
        total_steps: optimisation steps of the whole fit, passed to factories that take ``total_steps``.

    Returns:
        ``{"scheduler": ..., "interval": ..., "frequency": ...}``.

    Example:
        >>> opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
        >>> d = build_scheduler({"_target_": "pppkit.training.schedules.warmup_cosine", "warmup_steps": 10, "interval": "step"}, opt, 100)
        >>> d["interval"], round(opt.param_groups[0]["lr"], 3)
        ('step', 0.091)
    """
    target, kwargs = _kwargs(cfg, DEFAULT_SCHEDULER)
    interval = str(cfg.get("interval", "epoch"))
    if interval not in ("step", "epoch"):
        raise ValueError(f"scheduler.interval must be 'step' or 'epoch', got {interval!r}")
    try:
        takes_total = "total_steps" in inspect.signature(target).parameters
    except (TypeError, ValueError):  # builtins without a signature
        takes_total = False
    if takes_total:
        kwargs["total_steps"] = int(total_steps)
    return {"scheduler": target(optimizer, **kwargs), "interval": interval, "frequency": int(cfg.get("frequency", 1))}


def cosine_factor(
    step: int, total_steps: int, warmup_steps: int = 0, flat_fraction: float = 0.0, min_factor: float = 0.0
) -> float:
    """Learning-rate factor at ``step``: linear warm-up, flat, then cosine decay to ``min_factor``.

    Warm-up rises linearly from ``1 / (warmup_steps + 1)`` to 1 over ``warmup_steps``; the factor
    stays 1 until ``flat_fraction`` of ``total_steps`` (GDRNPP's flat-then-anneal; 0 = plain
    warm-up + cosine), then follows half a cosine down to ``min_factor`` at ``total_steps``
    (and stays there after).

    Example:
        >>> [round(cosine_factor(s, 10, warmup_steps=2, flat_fraction=0.5), 3) for s in (0, 1, 2, 5, 10)]
        [0.333, 0.667, 1.0, 1.0, 0.0]
    """
    if step < warmup_steps:
        return (step + 1) / (warmup_steps + 1)
    start = max(warmup_steps, int(round(flat_fraction * total_steps)))
    if step <= start:
        return 1.0
    progress = min(1.0, (step - start) / max(1, total_steps - start))
    return min_factor + (1.0 - min_factor) * 0.5 * (1.0 + math.cos(math.pi * progress))


def warmup_cosine(
    optimizer: torch.optim.Optimizer,
    total_steps: int,
    warmup_steps: int = 0,
    flat_fraction: float = 0.0,
    min_factor: float = 0.0,
) -> LRScheduler:
    """Per-step schedule of :func:`cosine_factor` (use with ``interval: step``).

    Args:
        optimizer: the optimizer (its ``lr`` is the peak).
        total_steps: optimisation steps of the whole fit.
        warmup_steps: linear warm-up steps.
        flat_fraction: fraction of ``total_steps`` at the peak before the cosine starts.
        min_factor: final learning rate as a fraction of the peak.

    Example:
        >>> opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=2.0)
        >>> sched = warmup_cosine(opt, total_steps=4)
        >>> [round(opt.param_groups[0]["lr"], 3) for _ in range(3) if opt.step() is None and sched.step() is None]
        [1.707, 1.0, 0.293]
    """
    if total_steps < 1:
        raise ValueError(f"total_steps must be >= 1, got {total_steps}")
    if warmup_steps < 0 or not 0.0 <= flat_fraction <= 1.0 or not 0.0 <= min_factor <= 1.0:
        raise ValueError(
            f"warmup_steps must be >= 0 and flat_fraction, min_factor in [0, 1], got {warmup_steps}, {flat_fraction}, {min_factor}"
        )
    return LambdaLR(optimizer, lambda s: cosine_factor(s, total_steps, warmup_steps, flat_fraction, min_factor))
