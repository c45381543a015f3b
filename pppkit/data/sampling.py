"""Epoch-keyed shuffling: each training epoch's order and augmentation depend on (seed, epoch) only.

A resumed run rebuilds its DataLoader, so anything drawn from the loader's own generator (the
order of ``shuffle=True``, the workers' base seeds) restarts and the resumed epoch differs from the
one the uninterrupted run saw. :class:`EpochSampler` instead permutes with a generator seeded by
``(seed, epoch)`` and yields ``(index, epoch)`` keys, from which the datasets seed their
augmentation; Lightning calls :meth:`EpochSampler.set_epoch` before every training epoch,
resumed ones included.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import Sampler

__all__ = ["EpochSampler", "seed_from"]


def seed_from(*values: int) -> int:
    """A 63-bit seed mixing the integers ``values`` (``numpy.random.SeedSequence``).

    Example:
        >>> seed_from(0, 1) == seed_from(0, 1) != seed_from(1, 0)
        True
    """
    return int(np.random.SeedSequence([int(v) for v in values]).generate_state(1, np.uint64)[0] >> 1)


class EpochSampler(Sampler[tuple[int, int]]):
    """Shuffled ``(index, epoch)`` keys over ``range(length)``, a fresh order every epoch.

    The order of epoch ``e`` is a function of ``(seed, e)`` only. ``set_epoch(e)`` chooses the
    epoch of the next pass (Lightning calls it before each training epoch); without it, every
    pass moves on to the next epoch.

    Args:
        length: number of samples.
        seed: seed of the orders.

    Example:
        >>> s = EpochSampler(4, seed=0)
        >>> first, second = list(s), list(s)
        >>> sorted(i for i, _ in first), {e for _, e in first}, {e for _, e in second}
        ([0, 1, 2, 3], {0}, {1})
        >>> s.set_epoch(0); list(s) == first
        True
    """

    def __init__(self, length: int, seed: int = 0) -> None:
        if int(length) < 0:
            raise ValueError(f"length must be >= 0, got {length}")
        self.length, self.seed, self.epoch = int(length), int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        """Make the next pass epoch ``epoch``."""
        if int(epoch) < 0:
            raise ValueError(f"epoch must be >= 0, got {epoch}")
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.length

    def __iter__(self) -> Iterator[tuple[int, int]]:
        epoch = self.epoch
        self.epoch += 1
        g = torch.Generator().manual_seed(seed_from(self.seed, epoch))
        return iter([(i, epoch) for i in torch.randperm(self.length, generator=g).tolist()])
