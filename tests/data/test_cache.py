"""The in-memory frame cache: the same samples as uncached reading, within its byte budget."""

import numpy as np
import pytest
import torch

from pppkit.data import PolarDataModule, PolarPoseDataset, make_sample
from pppkit.data.cache import FrameCache

ROI = {"in_size": 32, "out_size": 8, "zoom_scale": (0.5, 1.5), "zoom_shift": 0.3}


def _assert_same(a, b):
    assert set(a) == set(b)
    for key in a:
        assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), key


@pytest.mark.parametrize("split", ["train", "test"])
def test_cached_samples_equal_uncached(small_dataset, split):
    kw = {**ROI, "bbox_jitter": 0.2 if split == "test" else 0.0}
    plain = PolarPoseDataset(small_dataset, split, **kw)
    cached = PolarPoseDataset(small_dataset, split, cache_bytes=2**30, **kw)
    keys = [(i, e) for e in (0, 1) for i in range(len(plain))]  # epoch keys: the same zoom-in draws
    for key in keys + keys:  # the second pass reads from the cache only
        _assert_same(plain[key], cached[key])
    assert len(cached.cache) == len(cached) and cached.cache.hits == 2 * len(keys) - len(cached)
    assert len(plain.cache) == 0 and plain.cache.nbytes == 0  # budget 0: off


def test_window_sample_equals_the_full_frame_sample(small_dataset):
    """The window of a frame holds every pixel an ROI reads: the full-frame sample up to float32 rounding."""
    ds = PolarPoseDataset(small_dataset, "train", **ROI)
    for index in range(len(ds)):
        for epoch in range(3):
            s = ds[(index, epoch)]
            fr, full = ds.frames[index], ds.load_frame(index)
            ref = make_sample(
                torch.from_numpy(full["quad"]),
                torch.from_numpy(full["mask_visib"]),
                torch.from_numpy(full["normals"]),
                torch.from_numpy(full["nocs"]),
                torch.from_numpy(fr["R"]),
                torch.from_numpy(fr["t"]),
                torch.from_numpy(fr["K"]),
                torch.from_numpy(fr["bbox"]),
                ds.metas[fr["obj_id"]],
                roi=ds.roi,
                zoom_in=True,
                generator=ds._generator(index, epoch),
                scene_id=fr["scene_id"],
                im_id=fr["im_id"],
            )
            for key in set(s) - {"quad", "mask", "nocs", "normals"}:
                assert torch.equal(s[key], ref[key]), key
            assert torch.allclose(s["quad"], ref["quad"], atol=5e-5, rtol=0)  # seen: <= 2e-5
            same = s["mask"] == ref["mask"]  # a mask pixel can flip only at a nearest-neighbour tie
            assert same.float().mean() >= 0.98
            both = (same & (s["mask"] > 0)).expand(3, -1, -1)
            for key in ("nocs", "normals"):
                assert torch.allclose(s[key][both], ref[key][both], atol=1e-4, rtol=0), key


def test_budget_is_respected_and_frames_beyond_it_still_load(small_dataset):
    full = PolarPoseDataset(small_dataset, "train", cache_bytes=2**30, **ROI)
    [full[(i, 0)] for i in range(len(full))]
    sizes = [sum(a.nbytes for a in full._load_window(i).values()) for i in range(len(full))]
    budget = sizes[0] + sizes[1]  # the first two frames fit, no third does
    small = PolarPoseDataset(small_dataset, "train", cache_bytes=budget, **ROI)
    plain = PolarPoseDataset(small_dataset, "train", **ROI)
    for _ in range(2):
        for i in range(len(small)):
            _assert_same(plain[(i, 0)], small[(i, 0)])
            assert small.cache.nbytes <= budget
    assert len(small.cache) == 2 < len(small)


def test_frame_cache_contract():
    cache = FrameCache(100)
    arr = np.zeros(60, np.uint8)
    assert cache.put("a", {"x": arr}) and not cache.put("b", {"x": arr})
    got = cache.get("a")["x"]
    with pytest.raises(ValueError):
        got[0] = 1  # read-only view
    assert arr.flags.writeable  # the input is untouched
    assert cache.get("b") is None and (cache.hits, cache.misses) == (1, 1)
    with pytest.raises(ValueError, match="budget_bytes"):
        FrameCache(-1)
    with pytest.raises(TypeError, match="budget_bytes"):
        FrameCache(1.5)
    off = FrameCache(0)
    assert not off.put("a", {"x": arr}) and len(off) == 0


def test_datamodule_shares_one_budget_between_train_and_val(small_dataset):
    dm = PolarDataModule(str(small_dataset), roi={"in_size": 32, "out_size": 8}, num_workers=0, cache_bytes=2**30)
    dm.setup("fit")
    assert dm.datasets["train"].cache is dm.datasets["val"].cache is dm.cache
    dm.setup("test")
    assert dm.datasets["test"].cache.budget_bytes == 0  # read once: not cached
    workers = PolarDataModule(str(small_dataset), num_workers=2, cache_bytes=2**30)
    assert workers.cache.budget_bytes == 2**29  # each worker process holds its own share
