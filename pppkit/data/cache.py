"""In-memory cache of decoded frames, bounded by a byte budget and shared by all epochs.

:class:`~pppkit.data.PolarPoseDataset` stores in it, per frame, the pixels as read from the PNGs
(uint8 / uint16, compact) of the window of the image that any ROI of that frame can read
(:func:`~pppkit.data.datasets.roi_window`), so each PNG is decoded once and an epoch after the
first reads nothing from disk. The policy is *fill, then hold*: frames are stored while they fit
and never evicted; a frame beyond the budget is read from disk every time. With a training set
larger than the budget, this keeps a fixed share cached; an LRU over shuffled epochs would evict
each frame before its next use and thrash.

The cache lives in the process of the dataset that holds it; threads of that process (the
prefetching loader's, one per loader) share it, and :meth:`FrameCache.put` holds a lock. With ``DataLoader(num_workers=0)``
that is the main process. With workers, every worker has its own copy (its own budget), filled
by the frames that worker loads; unless the workers are persistent, they and their caches are
discarded after every epoch.
"""

from __future__ import annotations

import threading
from collections.abc import Hashable, Mapping

import numpy as np

__all__ = ["FrameCache"]


class FrameCache:
    """Arrays per key, held while their total size fits ``budget_bytes`` (fill, then hold; no eviction).

    Arrays are kept by reference (no copy: give it arrays nobody else writes to) and handed out as
    read-only views, so what :meth:`get` returns cannot be modified in place (copy it first); the
    arrays given to :meth:`put` are not modified.

    Args:
        budget_bytes: most bytes of array data held; 0 turns the cache off (nothing is stored).

    Example:
        >>> cache = FrameCache(1000)
        >>> cache.put("a", {"x": np.zeros(600, np.uint8)})
        True
        >>> cache.put("b", {"x": np.zeros(600, np.uint8)})  # beyond the budget: not stored
        False
        >>> cache.get("a")["x"].shape, cache.get("b"), cache.nbytes, len(cache)
        ((600,), None, 600, 1)
    """

    def __init__(self, budget_bytes: int) -> None:
        if isinstance(budget_bytes, bool) or not isinstance(budget_bytes, (int, np.integer)):
            raise TypeError(f"budget_bytes must be an int (bytes), got {type(budget_bytes).__name__}")
        if budget_bytes < 0:
            raise ValueError(f"budget_bytes must be >= 0 (0 = off), got {budget_bytes}")
        self.budget_bytes = int(budget_bytes)
        self.nbytes = 0
        self.hits = 0
        self.misses = 0
        self._store: dict[Hashable, dict[str, np.ndarray]] = {}
        self._lock = threading.Lock()

    def __getstate__(self) -> dict[str, object]:
        # a lock cannot be pickled (ddp_spawn and spawned loader workers pickle the data module)
        return {k: v for k, v in self.__dict__.items() if k != "_lock"}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._store)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._store

    def get(self, key: Hashable) -> dict[str, np.ndarray] | None:
        """The arrays stored under ``key`` (read-only views), or ``None`` (counted in ``hits`` / ``misses``)."""
        arrays = self._store.get(key)
        if arrays is None:
            self.misses += 1
        else:
            self.hits += 1
        return arrays

    def put(self, key: Hashable, arrays: Mapping[str, np.ndarray]) -> bool:
        """Store ``arrays`` under ``key`` if they fit in what is left of the budget; return whether they were stored."""
        size = sum(int(a.nbytes) for a in arrays.values())
        with self._lock:  # the check and the update of nbytes together: the budget holds across threads
            if key in self._store:
                return True
            if self.nbytes + size > self.budget_bytes:
                return False
            self._store[key] = {name: _read_only(a) for name, a in arrays.items()}
            self.nbytes += size
        return True

    def __repr__(self) -> str:
        return (
            f"FrameCache(frames={len(self)}, nbytes={self.nbytes}, budget_bytes={self.budget_bytes}, "
            f"hits={self.hits}, misses={self.misses})"
        )


def _read_only(array: np.ndarray) -> np.ndarray:
    view = np.asarray(array).view()
    view.flags.writeable = False
    return view
