"""Patch-PnP teacher curriculum: ground-truth NOCS and normals fed to Patch-PnP early in training.

Patch-PnP learns the mapping from dense correspondences to a pose only once the decoder's maps
carry the pose; from scratch the two wait on each other (on the CPU demo the dense maps gave a
RANSAC-PnP rotation of about 40° while Patch-PnP still predicted the mean pose). Showing
Patch-PnP the ground-truth maps of a random share of the samples, inside the ground-truth mask,
lets it learn the mapping from the first step; the share falls linearly to zero, so the end of
training and evaluation see predicted maps only.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor

from pppkit.models.interface import PoseOutput

__all__ = ["teacher_fraction", "teacher_maps", "teacher_samples"]


def teacher_fraction(step: int, steps: int) -> float:
    """Share of samples given ground-truth maps at optimisation ``step``: ``1 − step / steps``, 0 from ``steps`` on.

    Example:
        >>> [teacher_fraction(s, 4) for s in (0, 1, 4, 9)]
        [1.0, 0.75, 0.0, 0.0]
        >>> teacher_fraction(0, 0)
        0.0
    """
    if steps < 0 or step < 0:
        raise ValueError(f"step and steps must be >= 0, got {step}, {steps}")
    return max(0.0, 1.0 - step / steps) if steps > 0 else 0.0


def teacher_samples(batch_size: int, fraction: float, seed: int) -> Tensor:
    """Which samples get ground-truth maps: ``(B,)`` bool, each with probability ``fraction``.

    Drawn from a generator seeded with ``seed`` (the optimisation step), not the global RNG, so a
    resumed run draws the same samples.

    Example:
        >>> teacher_samples(4, 1.0, seed=0).tolist(), teacher_samples(4, 0.0, seed=0).tolist()
        ([True, True, True, True], [False, False, False, False])
    """
    generator = torch.Generator().manual_seed(int(seed))
    return torch.rand(batch_size, generator=generator) < fraction


def teacher_maps(maps: PoseOutput, batch: Mapping[str, Tensor], use: Tensor) -> PoseOutput:
    """Predicted maps with the ground-truth NOCS and normals inside the ground-truth mask of the samples ``use``.

    Outside the mask (and for the other samples) the predicted values stay, so Patch-PnP's
    background input looks as it will at test time. The mask logits stay predicted.

    Args:
        maps: the model's predicted :class:`~pppkit.models.PoseOutput` (maps (B, ·, s, s)).
        batch: holds ``mask`` (B, 1, s, s), ``nocs`` and ``normals`` (B, 3, s, s), ground truth.
        use: (B,) bool, the samples that get ground truth.

    Returns:
        :class:`~pppkit.models.PoseOutput` (a new tuple; ``maps`` is not modified).

    Example:
        >>> maps = PoseOutput(torch.zeros(2, 1, 2, 2), torch.zeros(2, 3, 2, 2), normals=torch.zeros(2, 3, 2, 2))
        >>> gt = {"mask": torch.ones(2, 1, 2, 2), "nocs": torch.ones(2, 3, 2, 2), "normals": torch.ones(2, 3, 2, 2)}
        >>> teacher_maps(maps, gt, torch.tensor([True, False])).nocs[:, 0, 0, 0].tolist()
        [1.0, 0.0]
    """
    B = maps.nocs.shape[0]
    if use.shape != (B,) or use.dtype != torch.bool:
        raise ValueError(f"use must be a ({B},) bool tensor, got {tuple(use.shape)} {use.dtype}")
    where = (batch["mask"] > 0.5) & use.to(maps.nocs.device).view(B, 1, 1, 1)
    nocs = torch.where(where, batch["nocs"].to(maps.nocs.dtype), maps.nocs)
    normals = (
        None if maps.normals is None else torch.where(where, batch["normals"].to(maps.normals.dtype), maps.normals)
    )
    return maps._replace(nocs=nocs, normals=normals)
