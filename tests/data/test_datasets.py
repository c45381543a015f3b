import shutil

import numpy as np
import pytest
import torch

from pppkit.data import (
    DEFAULT_CAMERA,
    SAMPLE_KEYS,
    PolarDataModule,
    PolarPoseDataset,
    SimulatedPolarDataset,
    load_split,
)
from pppkit.geometry import allocentric_to_egocentric, site_decode
from pppkit.io import load_models_info, save_models_info

FLOAT_KEYS = {
    "quad",
    "eta",
    "K",
    "K_roi",
    "roi_center",
    "roi_size",
    "coords2d",
    "mask",
    "nocs",
    "normals",
    "R",
    "t",
    "R_allo",
    "site",
    "points",
    "extents",
    "diameter",
    "sym_R",
    "sym_t",
}


def _check_batch(batch, B, S, s, M):
    assert set(batch) == set(SAMPLE_KEYS)
    shapes = {
        "quad": (B, 4, 3, S, S),
        "eta": (B,),
        "interfaces": (B,),
        "K": (B, 3, 3),
        "K_roi": (B, 3, 3),
        "roi_center": (B, 2),
        "roi_size": (B,),
        "coords2d": (B, 2, s, s),
        "mask": (B, 1, s, s),
        "nocs": (B, 3, s, s),
        "normals": (B, 3, s, s),
        "R": (B, 3, 3),
        "t": (B, 3),
        "R_allo": (B, 3, 3),
        "site": (B, 3),
        "points": (B, 1000, 3),
        "extents": (B, 3),
        "diameter": (B,),
        "sym_R": (B, M, 3, 3),
        "sym_t": (B, M, 3),
        "symmetric": (B,),
        "obj_id": (B,),
        "scene_id": (B,),
        "im_id": (B,),
    }
    for key, shape in shapes.items():
        assert tuple(batch[key].shape) == shape, key
        if key in FLOAT_KEYS:
            assert batch[key].dtype == torch.float32, key
    assert batch["symmetric"].dtype == torch.bool
    assert batch["obj_id"].dtype == batch["im_id"].dtype == batch["scene_id"].dtype == torch.int64
    assert batch["mask"].min() >= 0 and batch["mask"].max() <= 1  # covered fractions (coverage targets)
    assert batch["interfaces"].dtype == torch.int64 and bool((batch["interfaces"] >= 1).all())
    assert batch["quad"].min() >= 0
    m = (batch["mask"] > 0).expand(-1, 3, -1, -1)
    assert (batch["nocs"][~m] == 0).all() and (batch["normals"][~m] == 0).all()
    assert batch["nocs"].max() <= 1 and batch["nocs"].min() >= 0
    n = batch["normals"].norm(dim=1)[batch["mask"][:, 0] > 0]  # unit on every covered cell, slivers too
    assert torch.allclose(n, torch.ones_like(n), atol=1e-4)


def _check_targets_decode(batch, s):
    t = site_decode(
        batch["site"].double(),
        batch["K"].double(),
        batch["roi_center"].double(),
        batch["roi_size"].double(),
        s,
    )
    assert torch.allclose(t, batch["t"].double(), atol=1e-5)
    R = allocentric_to_egocentric(batch["R_allo"].double(), batch["t"].double())
    assert torch.allclose(R, batch["R"].double(), atol=1e-5)
    # the identity pads the symmetry sets and is always first
    assert torch.allclose(batch["sym_R"][:, 0], torch.eye(3).expand(len(R), 3, 3))


def test_datamodule_on_disk_shapes_and_targets(small_dataset):
    dm = PolarDataModule(str(small_dataset), roi={"in_size": 32, "out_size": 8}, batch_size=3, num_workers=0, seed=1)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    _check_batch(batch, 3, 32, 8, 1)  # only the bottle is symmetric: no padding
    _check_targets_decode(batch, 8)
    split = load_split(small_dataset)
    val = next(iter(dm.val_dataloader()))
    n_val = sum(len(ids) for ids in split["val"].values())
    _check_batch(val, min(3, n_val), 32, 8, 1)
    dm.setup("test")
    assert len(dm.test_dataloader().dataset) == sum(len(ids) for ids in split["test"].values())
    info = dm.object_info()
    assert [i["name"] for i in info] == ["cup", "can"] and [i["symmetric"] for i in info] == [False, False]
    assert info[1]["eta"] == 1.35 and len(info[0]["extents"]) == 3
    assert [i["interfaces"] for i in info] == [1, 1]


@pytest.mark.parametrize("targets", ["coverage", "nearest"])
def test_gt_roi_and_roi_intrinsics(small_dataset, targets):
    ds = PolarPoseDataset(small_dataset, "test", ["cup"], in_size=64, out_size=16, targets=targets)
    s = ds[0]
    fr = ds.frames[0]
    x, y, w, h = fr["bbox"]
    assert torch.allclose(s["roi_center"], torch.tensor([x + w / 2, y + h / 2], dtype=torch.float32))
    assert s["roi_size"].item() == pytest.approx(1.5 * max(w, h))
    # the object centre projected with K_roi lands where SITE says (ROI pixel units, in_size grid)
    p = s["K_roi"].double() @ s["t"].double()
    uv = p[:2] / p[2]
    expected = (s["site"][:2].double() + 0.5) * 64 - 0.5
    assert torch.allclose(uv, expected, atol=1e-3)
    # NOCS targets are the visible surface: each mask pixel's NOCS, taken to the model frame
    # ((nocs - 0.5) * extents), posed with (R, t) and projected with the full-image K, lands on
    # that pixel's centre in the image (the output grid of the ROI); with coverage targets on the
    # fully covered cells (a partly covered cell's mean lies at its covered part's centroid)
    from pppkit.geometry import roi_pixel_grid

    for i in range(len(ds)):
        s = ds[i]
        m = s["mask"][0] > (0.5 if targets == "nearest" else 0.999)
        if targets == "nearest":
            assert set(torch.unique(s["mask"]).tolist()) <= {0.0, 1.0}
        assert m.sum() > 20
        model = (s["nocs"][:, m].T.double() - 0.5) * s["extents"].double()
        uvw = (model @ s["R"].double().T + s["t"].double()) @ s["K"].double().T
        pixel = roi_pixel_grid(s["roi_center"][None], s["roi_size"][None], 16)[0][:, m].T.double()
        err = (uvw[:, :2] / uvw[:, 2:] - pixel).norm(dim=1) / (float(s["roi_size"]) / 16)  # output pixels
        assert err.median() < 0.02 and err.max() < 0.5, (i, float(err.median()), float(err.max()))


def test_simulated_dataset_and_determinism():
    cam = DEFAULT_CAMERA.scaled(0.25)
    a = SimulatedPolarDataset(["fork", "bottle"], length=4, seed=5, camera=cam, in_size=32, out_size=8)
    b = SimulatedPolarDataset(["fork", "bottle"], length=4, seed=5, camera=cam, in_size=32, out_size=8)
    sa, sb = a[1], b[1]
    for key in SAMPLE_KEYS:
        assert torch.equal(sa[key], sb[key]), key
    assert sa["obj_id"].item() == 6 and a[0]["obj_id"].item() == 4
    assert sa["interfaces"].item() == 4 and a[0]["interfaces"].item() == 1  # thin-walled glass, opaque metal
    assert sa["symmetric"].item() and not a[0]["symmetric"].item()
    assert sa["sym_R"].shape == a[0]["sym_R"].shape == (315, 3, 3)
    c = SimulatedPolarDataset(["fork", "bottle"], length=4, seed=6, camera=cam, in_size=32, out_size=8)
    assert not torch.equal(c[1]["quad"], sa["quad"])
    with pytest.raises(IndexError):
        a[4]


def test_datamodule_simulated_deterministic_with_workers():
    kw = {
        "objects": ["knife"],
        "roi": {"in_size": 32, "out_size": 8},
        "batch_size": 2,
        "num_workers": 2,
        "seed": 3,
        "train_length": 4,
        "val_length": 2,
        "camera": {"scale": 0.2},
    }
    batches = []
    for _ in range(2):
        dm = PolarDataModule(None, **kw)
        dm.setup("fit")
        batches.append(next(iter(dm.train_dataloader())))
    for key in SAMPLE_KEYS:
        assert torch.equal(batches[0][key], batches[1][key]), key
    _check_batch(batches[0], 2, 32, 8, 1)
    _check_targets_decode(batches[0], 8)


def test_zoom_in_varies_in_training_only(small_dataset):
    train = PolarPoseDataset(small_dataset, "train", ["cup"], in_size=32, out_size=8)
    test = PolarPoseDataset(small_dataset, "test", ["cup"], in_size=32, out_size=8)
    assert not torch.equal(train[0]["roi_center"], train[0]["roi_center"])  # a fresh zoom-in each call
    assert torch.equal(test[0]["roi_center"], test[0]["roi_center"])
    jit = PolarPoseDataset(small_dataset, "test", ["cup"], in_size=32, out_size=8, bbox_jitter=0.1)
    assert not torch.equal(jit[0]["roi_center"], test[0]["roi_center"])
    assert torch.equal(jit[0]["roi_center"], jit[0]["roi_center"])  # test jitter is fixed per sample


def test_bad_arguments(small_dataset, tmp_path):
    with pytest.raises(ValueError, match="split"):
        PolarPoseDataset(small_dataset, "validation")
    with pytest.raises(FileNotFoundError, match="nowhere"):
        PolarPoseDataset(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="bbox"):
        PolarPoseDataset(small_dataset, "all", bbox="detector")
    with pytest.raises(FileNotFoundError, match="models_info.json"):
        PolarPoseDataset(small_dataset, "all", models_root=tmp_path)
    assert np.isclose(
        PolarPoseDataset(small_dataset, "all", ["cup"], etas={"cup": 1.7})[0]["eta"].item(),
        1.7,
    )


def test_interfaces_come_from_models_info(small_dataset, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(small_dataset / "models", models)
    infos = load_models_info(models / "models_info.json")
    assert [infos[i]["interfaces"] for i in sorted(infos)] == [1, 1]  # written by the render
    infos[1]["interfaces"] = 2  # a user's solid glass cup
    save_models_info(models / "models_info.json", infos)
    assert PolarPoseDataset(small_dataset, "all", ["cup"], models_root=models)[0]["interfaces"].item() == 2
    del infos[1]["interfaces"]  # a dataset written without it: the zoo's count, else 1
    save_models_info(models / "models_info.json", infos)
    assert PolarPoseDataset(small_dataset, "all", ["cup"], models_root=models)[0]["interfaces"].item() == 1


def _epoch_batches(dm, epochs):
    """Batches of the train loader over ``epochs``, Lightning-style: set_epoch before each pass."""
    loader = dm.train_dataloader()
    out = {}
    for e in epochs:
        loader.sampler.set_epoch(e)
        out[e] = list(loader)
    return out


@pytest.mark.parametrize("workers", [0, 2])
def test_resumed_epoch_repeats_order_and_augmentation_exactly(workers):
    kw = dict(
        objects=["cup"],
        roi={"in_size": 32, "out_size": 8},
        batch_size=2,
        num_workers=workers,
        seed=4,
        train_length=6,
        camera={"scale": 0.2},
    )
    straight = _epoch_batches(PolarDataModule(None, **kw), [0, 1, 2])
    resumed = _epoch_batches(PolarDataModule(None, **kw), [2])  # a new process would do this
    assert len(resumed[2]) == len(straight[2]) > 1
    for a, b in zip(straight[2], resumed[2]):
        for key in ("quad", "roi_center", "roi_size", "nocs", "im_id"):
            assert torch.equal(a[key], b[key]), key
    # and the epochs differ from each other (new order and new zoom-in every epoch)
    ids = {e: torch.cat([b["im_id"] for b in bs]).tolist() for e, bs in straight.items()}
    assert sorted(ids[0]) == sorted(ids[1]) == sorted(ids[2])
    centers = {e: torch.cat([b["roi_center"] for b in bs]) for e, bs in straight.items()}
    assert not torch.equal(centers[1], centers[2])


def test_epoch_sampler_and_keys():
    from pppkit.data import EpochSampler

    s = EpochSampler(10, seed=1)
    e0, e1 = list(s), list(s)  # without set_epoch every pass is the next epoch
    assert {e for _, e in e0} == {0} and {e for _, e in e1} == {1}
    assert sorted(i for i, _ in e0) == list(range(10)) and e0 != e1
    s.set_epoch(1)
    assert list(s) == e1 and list(EpochSampler(10, seed=2)) != e0
    with pytest.raises(ValueError, match="epoch"):
        s.set_epoch(-1)
    ds = SimulatedPolarDataset(
        ["can"], length=2, seed=0, camera=DEFAULT_CAMERA.scaled(0.2), in_size=32, out_size=8, train=True
    )
    a, b, c = ds[(1, 3)], ds[(1, 3)], ds[(1, 4)]
    assert torch.equal(a["roi_center"], b["roi_center"]) and not torch.equal(a["roi_center"], c["roi_center"])
    with pytest.raises(KeyError, match="index, epoch"):
        ds[(1, 2, 3)]
    with pytest.raises(IndexError):
        ds[(2, 0)]
    with pytest.raises(IndexError):
        ds[-1]
