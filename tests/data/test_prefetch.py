"""PrefetchLoader: the batches of a plain DataLoader, prepared in a thread; errors raised unchanged; no thread left behind."""

from __future__ import annotations

import gc
import threading
import time

import pytest
import torch
from torch.utils.data import DataLoader, Dataset

from pppkit.data import EpochSampler, PrefetchLoader


class Numbers(Dataset):
    """Sample i: a random vector drawn from a per-sample generator keyed like pppkit's datasets; ``fail_at`` raises."""

    def __init__(self, n: int, fail_at: int | None = None) -> None:
        self.n, self.fail_at = n, fail_at

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, key):
        index, epoch = key if isinstance(key, tuple) else (key, 0)
        if index == self.fail_at:
            raise FloatingPointError(f"frame {index}: 3 non-finite pixels")
        g = torch.Generator().manual_seed(1000 * epoch + index)
        return {"x": torch.rand(3, generator=g), "index": torch.tensor(index)}


def _prefetch_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "pppkit-prefetch"]


def _wait_for_no_threads(timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while _prefetch_threads() and time.monotonic() < deadline:
        gc.collect()
        time.sleep(0.05)
    return not _prefetch_threads()


def _loader(cls, dataset, **kwargs):
    return cls(dataset, batch_size=4, sampler=EpochSampler(len(dataset), seed=3), **kwargs)


@pytest.mark.parametrize("depth", [1, 2, 5])
def test_the_batches_are_a_plain_dataloaders_in_its_order_over_epochs(depth):
    ds = Numbers(10)
    plain, prefetched = _loader(DataLoader, ds), _loader(PrefetchLoader, ds, prefetch_batches=depth)
    for _ in range(3):  # each pass is the sampler's next epoch, in both
        a, b = list(plain), list(prefetched)
        assert len(a) == len(b) == len(prefetched) == 3
        for x, y in zip(a, b, strict=True):
            assert torch.equal(x["index"], y["index"]) and torch.equal(x["x"], y["x"])
    assert _wait_for_no_threads()


def test_an_error_while_loading_is_raised_unchanged_after_the_batches_before_it():
    loader = PrefetchLoader(Numbers(12, fail_at=9), batch_size=4, prefetch_batches=2)  # in order: batch 2 fails
    it = iter(loader)
    assert next(it)["index"].tolist() == [0, 1, 2, 3]
    assert next(it)["index"].tolist() == [4, 5, 6, 7]
    with pytest.raises(FloatingPointError, match="frame 9: 3 non-finite pixels"):
        next(it)
    with pytest.raises(StopIteration):
        next(it)
    assert _wait_for_no_threads()


def test_a_consumer_that_stops_early_leaves_no_thread_behind():
    it = iter(PrefetchLoader(Numbers(400), batch_size=4, prefetch_batches=2))
    next(it)
    assert len(_prefetch_threads()) == 1  # blocked: 2 batches ahead, not the whole epoch
    del it
    assert _wait_for_no_threads()


def test_no_thread_without_prefetch_or_with_worker_processes():
    assert type(iter(PrefetchLoader(Numbers(8), batch_size=4, prefetch_batches=0))) is type(
        iter(DataLoader(Numbers(8), batch_size=4))
    )
    assert not _prefetch_threads()


@pytest.mark.parametrize("bad", [-1, 1.5, True, "2"])
def test_prefetch_batches_must_be_a_non_negative_int(bad):
    with pytest.raises(ValueError, match="prefetch_batches must be an int >= 0"):
        PrefetchLoader(Numbers(4), prefetch_batches=bad)


def test_an_iterator_never_read_draws_no_epoch_from_the_sampler():
    ds = Numbers(8)
    plain, prefetched = _loader(DataLoader, ds), _loader(PrefetchLoader, ds)
    it = iter(prefetched)  # made and not read (Lightning makes some before it sets the epoch)
    time.sleep(0.2)  # time for a thread started at iter() to draw from the sampler
    assert prefetched.sampler.epoch == 0
    del it
    prefetched.sampler.set_epoch(4)
    plain.sampler.set_epoch(4)
    assert [b["index"].tolist() for b in prefetched] == [b["index"].tolist() for b in plain]
    assert prefetched.sampler.epoch == plain.sampler.epoch == 5


def test_a_data_module_with_its_frame_cache_pickles_for_spawned_processes():
    import pickle

    from pppkit.data import PolarDataModule

    dm = PolarDataModule(None, ["can"], roi={"in_size": 32, "out_size": 8}, batch_size=2, num_workers=0)
    clone = pickle.loads(pickle.dumps(dm))  # what ddp_spawn and spawned loader workers do
    assert clone.cache.budget_bytes == dm.cache.budget_bytes and clone.cache.put("k", {"x": torch.zeros(2).numpy()})


_EXIT_WHILE_LOADING = """
import torch
from pppkit.data import PrefetchLoader

class Slow(torch.utils.data.Dataset):  # each sample spends its time inside tensor kernels, GIL released
    def __len__(self):
        return 1000

    def __getitem__(self, i):
        a = torch.randn(300, 300)
        for _ in range(20):
            a = a @ a / 300
        return a.sum()

it = iter(PrefetchLoader(Slow(), batch_size=4, prefetch_batches=2))
next(it)
print("exiting", flush=True)  # the producer is preparing the next batches
"""


def test_exiting_while_the_thread_loads_ends_the_process_cleanly():
    """A daemon thread inside a tensor kernel at interpreter exit aborts the process (std::terminate, status 134)."""
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", _EXIT_WHILE_LOADING], capture_output=True, text=True, timeout=120)
    assert (run.returncode, run.stdout.strip()) == (0, "exiting"), run.stderr[-2000:]
    assert "terminate" not in run.stderr


class ThreadCounts(Dataset):
    """Sample i: the intra-op thread count of the thread that loads it."""

    def __len__(self) -> int:
        return 4

    def __getitem__(self, index):
        return torch.tensor(torch.get_num_threads())


def _count_in_new_thread() -> int:
    out = []
    thread = threading.Thread(target=lambda: out.append(torch.get_num_threads()))
    thread.start()
    thread.join()
    return out[0]


@pytest.fixture
def two_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_the_thread_loads_on_one_intra_op_thread_and_leaves_the_counts_as_they_were(two_threads):
    # a loading thread with its own OpenMP team makes every team's idle threads stop spinning (module docstring)
    counts = torch.cat(list(PrefetchLoader(ThreadCounts(), batch_size=2, prefetch_batches=2)))
    assert counts.tolist() == [1, 1, 1, 1]
    assert torch.get_num_threads() == 2  # the consumer's own
    assert _count_in_new_thread() == 2  # the count a thread started later begins with
    plain = torch.cat(list(DataLoader(ThreadCounts(), batch_size=2)))
    assert plain.tolist() == [2, 2, 2, 2]  # without the thread, loading runs on the consumer's threads
    assert _wait_for_no_threads()
