"""Loading off the critical path without a worker process: the next batches prepared in a thread.

With ``num_workers=0`` a DataLoader prepares each batch in the training process between two
optimisation steps, so the step waits for it. A loader worker process takes it off the critical
path, but on a machine with few cores its process competes with the compute threads and pays for
its own copy of the frame cache. :class:`PrefetchLoader` instead keeps the single-process loader
and runs it in one background thread, ``prefetch_batches`` batches ahead of the consumer. The
tensor kernels of loading (crops, resampling) and of training release the GIL, so they overlap.

The thread runs its tensor kernels on one intra-op thread. With the default count, its first
parallel kernel gives it an OpenMP team of its own; the teams' threads then outnumber the cores, and
OpenMP (libgomp) stops letting idle threads spin, in every team, for as long as the thread lives:
each parallel kernel of the training step then waits for its workers to be woken, and on a 2-core
CPU the step ran 10–45 % slower, loading or not. The intra-op thread count of the consumer, and the
count later threads start from, are left as they were.

The batches are the same, in the same order, as those of a plain ``DataLoader`` with the same
arguments: one thread draws them, in turn, from the same sampler and generator. An exception
raised while loading is raised again, unchanged, by the ``next()`` that would have returned that
batch. At interpreter exit every producer still running is stopped and waited for (it ends after
the batch it is preparing, waiting at most 30 s for each): a daemon thread caught inside a tensor kernel
when the interpreter finalises aborts the process (``std::terminate``, exit status 134).
"""

from __future__ import annotations

import atexit
import queue
import threading
from collections.abc import Iterator
from typing import Any

import torch
from torch.utils.data import DataLoader

__all__ = ["PrefetchLoader"]

_DONE = object()
_POLL_S = 0.1  # how often a blocked producer checks whether its consumer has gone
_EXIT_WAIT_S = 30.0  # at interpreter exit, how long to wait for each running producer to finish its batch

# the running producers' stop events and threads (not their consumers: a dropped consumer is still collected)
_RUNNING: set[tuple[threading.Event, threading.Thread]] = set()


@atexit.register
def _stop_running_producers() -> None:
    """Stop every running producer and wait for it to leave its batch before the interpreter finalises."""
    running = list(_RUNNING)
    for stop, _ in running:
        stop.set()
    for _, thread in running:
        thread.join(_EXIT_WAIT_S)


class _Raised:
    """An exception raised by the producer, carried to the consumer."""

    def __init__(self, error: BaseException) -> None:
        self.error = error


def _put(q: queue.Queue[Any], stop: threading.Event, item: Any) -> bool:
    """Put ``item`` on ``q`` unless ``stop`` is set while waiting for room; return whether it was put."""
    while not stop.is_set():
        try:
            q.put(item, timeout=_POLL_S)
            return True
        except queue.Full:
            continue
    return False


def _single_threaded(ready: threading.Event) -> None:
    """Give the calling thread one intra-op thread, then set ``ready``."""
    try:
        torch.get_num_threads()  # this thread's count fixed first: later changes elsewhere leave it alone
        torch.set_num_threads(1)  # also the count threads not yet started read: the consumer restores it
    finally:
        ready.set()


def _produce(source: Iterator[Any], q: queue.Queue[Any], stop: threading.Event, ready: threading.Event) -> None:
    # holds the queue and the event, not the consumer: a consumer dropped early is collected and stops it
    try:
        _single_threaded(ready)
        for item in source:
            if not _put(q, stop, item):
                return
        _put(q, stop, _DONE)
    except BaseException as error:  # noqa: BLE001 - carried to the consumer and raised there
        _put(q, stop, _Raised(error))
    finally:
        _RUNNING.discard((stop, threading.current_thread()))


class _ThreadedIterator:
    """Iterates ``source`` in a daemon thread, at most ``depth`` items ahead of :meth:`__next__`."""

    def __init__(self, source: Iterator[Any], loader: DataLoader, depth: int) -> None:
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=depth)
        self._stop = threading.Event()
        self._source: Iterator[Any] | None = source
        self._loader = loader
        self._finished = False

    def _start(self) -> None:
        # at the first next(), as a plain loader first reads its sampler then: an iterator made and
        # never used (Lightning makes some) must not draw an epoch from the sampler
        source, self._source = self._source, None
        threads = torch.get_num_threads()  # also fixes this thread's count before the producer changes the default
        ready = threading.Event()
        thread = threading.Thread(
            target=_produce, args=(source, self._queue, self._stop, ready), name="pppkit-prefetch", daemon=True
        )
        _RUNNING.add((self._stop, thread))
        thread.start()
        ready.wait()
        torch.set_num_threads(threads)  # the default for threads started later, as it was

    def __iter__(self) -> _ThreadedIterator:
        return self

    def __len__(self) -> int:
        return len(self._loader)

    def __next__(self) -> Any:
        if self._finished:
            raise StopIteration
        if self._source is not None:
            self._start()
        item = self._queue.get()
        if item is _DONE or isinstance(item, _Raised):
            self._finished = True
            self.close()
            if isinstance(item, _Raised):
                raise item.error
            raise StopIteration
        return item

    def close(self) -> None:
        """Stop the producer (it ends after the batch it is preparing); also when the consumer stops early."""
        self._stop.set()

    def __del__(self) -> None:
        self._stop.set()


class PrefetchLoader(DataLoader):
    """A :class:`~torch.utils.data.DataLoader` that, single-process, prepares its next batches in a thread.

    Takes every ``DataLoader`` argument, plus ``prefetch_batches``: how many batches the thread
    may prepare ahead (``0``: none, a plain ``DataLoader``). With ``num_workers > 0`` the worker
    processes prefetch (``prefetch_factor``) and no thread is started.

    Example:
        >>> loader = PrefetchLoader(list(range(10)), batch_size=4, prefetch_batches=2)
        >>> [b.tolist() for b in loader]
        [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9]]
    """

    def __init__(self, *args: Any, prefetch_batches: int = 2, **kwargs: Any) -> None:
        if isinstance(prefetch_batches, bool) or not isinstance(prefetch_batches, int) or prefetch_batches < 0:
            raise ValueError(f"prefetch_batches must be an int >= 0 (0 = off), got {prefetch_batches!r}")
        super().__init__(*args, **kwargs)
        self.prefetch_batches = prefetch_batches

    def __iter__(self) -> Iterator[Any]:
        source = super().__iter__()
        if self.num_workers > 0 or self.prefetch_batches == 0:
            return source
        return _ThreadedIterator(source, self, self.prefetch_batches)
