"""BOP-layout datasets read for training: write_bop_dataset -> BopPolarDataset gives back PolarPoseDataset's
samples; a render with an annotated companion becomes a multi-object BOP dataset whose masks keep the occlusion."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pppkit.data import (
    BOP_TARGETS,
    BopPolarDataset,
    PolarDataModule,
    PolarPoseDataset,
    annotate_dataset,
    bop_split,
    read_image,
    write_bop_dataset,
    write_dataset,
)
from pppkit.sim import DEFAULT_CAMERA, SceneConfig, get_object

CUP, CAN = get_object("cup").obj_id, get_object("can").obj_id


@pytest.fixture(scope="module")
def multi(tmp_path_factory):
    """Cup frames with the can as an annotated companion in front of it; annotated, then written as BOP."""
    root = tmp_path_factory.mktemp("multi") / "sim"
    write_dataset(
        root,
        ["cup"],
        num_frames=6,
        seed=1,
        camera=DEFAULT_CAMERA.scaled(0.25),
        train_fraction=0.5,
        config={"companions": ["can"], "num_clutter": [0, 0], "distance": [0.45, 0.5]},
        progress=False,
    )
    # single-instance frames (no room for the can) keep per-frame names: the simulator's maps are replaced
    annotate_dataset(root, progress=False, overwrite=True)
    out = root.parent / "bop"
    write_bop_dataset(root, out, splits=("train", "test"))
    return root, out


def _mask(path):
    return read_image(path) > 0


def test_the_occluded_objects_mask_excludes_the_occluder(multi):
    root, out = multi
    gt = json.loads((root / "cup" / "scene_gt.json").read_text())
    pairs = [int(i) for i, objs in gt.items() if [o["obj_id"] for o in objs] == [CUP, CAN]]
    assert len(pairs) >= 3
    overlap = 0
    for im_id in pairs:
        cup_visib = _mask(root / "cup" / "mask_visib" / f"{im_id:06d}_000000.png")
        cup_full = _mask(root / "cup" / "mask" / f"{im_id:06d}_000000.png")
        can_visib = _mask(root / "cup" / "mask_visib" / f"{im_id:06d}_000001.png")
        # the simulator's own cup mask (the can is an occluder to it) is the rebuilt one, pixel for pixel
        np.testing.assert_array_equal(cup_visib, _mask(root / "cup" / "mask_visib" / f"{im_id:06d}.png"))
        assert not (cup_visib & can_visib).any()
        overlap += int((cup_full & can_visib).sum())
    assert overlap > 50  # the can does hide part of the cup
    for split in ("train", "test"):  # and the BOP copy holds the same masks
        for scene_im in (out / split / f"{CUP:06d}" / "mask_visib").glob("*_000001.png"):
            np.testing.assert_array_equal(_mask(scene_im), _mask(root / "cup" / "mask_visib" / scene_im.name))


def test_reads_every_instance_with_bop_scene_ids(multi):
    root, out = multi
    ds = BopPolarDataset(out, "test", in_size=32, out_size=8)
    targets = json.loads((out / BOP_TARGETS).read_text())
    assert sum(t["inst_count"] for t in targets) == len(ds) and {m.name for m in ds.metas.values()} == {"cup", "can"}
    assert {(f["scene_id"], f["im_id"], f["obj_id"]) for f in ds.frames} == {
        (t["scene_id"], t["im_id"], t["obj_id"]) for t in targets
    }
    s = ds[0]
    assert s["quad"].shape == (4, 3, 32, 32) and s["nocs"].shape == (3, 8, 8) and int(s["scene_id"]) == CUP
    # the targets file picks the test instances; objects= keeps some of them
    (out / "only_cup.json").write_text(json.dumps([t for t in targets if t["obj_id"] == CUP]))
    assert {
        f["obj_id"] for f in BopPolarDataset(out, "test", targets_file="only_cup.json", in_size=32, out_size=8).frames
    } == {CUP}
    assert {f["obj_id"] for f in BopPolarDataset(out, "test", ["can"], in_size=32, out_size=8).frames} == {CAN}


def test_round_trip_gives_back_the_samples(small_dataset, tmp_path):
    out = tmp_path / "bop"
    write_bop_dataset(small_dataset, out, splits=("train", "test"))
    ours = PolarPoseDataset(small_dataset, "test", in_size=32, out_size=8)
    back = BopPolarDataset(out, "test", in_size=32, out_size=8)
    key = lambda f: (f["scene_id"], f["im_id"], f["obj_id"])  # noqa: E731
    order_a = sorted(range(len(ours)), key=lambda i: key(ours.frames[i]))
    order_b = sorted(range(len(back)), key=lambda i: key(back.frames[i]))
    assert len(order_a) == len(order_b) > 0
    for i, j in zip(order_a, order_b, strict=True):
        a, b = ours[i], back[j]
        assert a.keys() == b.keys()
        for k in a:
            torch.testing.assert_close(a[k], b[k], rtol=0, atol=1e-12 if a[k].dtype == torch.float64 else 0, msg=k)
    # training images: the written "train" split (split.json's "val" frames are a split of their own)
    split = bop_split(out)
    assert sum(len(v) for v in split["train"].values()) == len(PolarPoseDataset(small_dataset, "train"))


def test_datamodule_reads_a_bop_dataset(multi):
    _, out = multi
    dm = PolarDataModule(
        str(out), layout="bop", roi={"in_size": 32, "out_size": 8}, batch_size=2, num_workers=0, cache_bytes=0
    )
    dm.setup("fit")
    assert len(dm.datasets["train"]) + len(dm.datasets["val"]) == sum(
        len(v) for v in (dm.datasets["train"].frames, dm.datasets["val"].frames)
    )
    batch = next(iter(dm.train_dataloader()))
    assert batch["quad"].shape == (2, 4, 3, 32, 32)
    assert {o["name"] for o in dm.object_info()} == {"cup", "can"}
    with pytest.raises(ValueError, match="layout must be"):
        PolarDataModule(str(out), layout="coco")


def test_bop_errors(multi, tmp_path):
    _, out = multi
    (tmp_path / "bad.json").write_text(json.dumps([{"scene_id": CUP, "im_id": 999, "obj_id": CUP, "inst_count": 1}]))
    with pytest.raises(ValueError, match="image 999 is not in"):
        bop_split(out, targets_file=str(tmp_path / "bad.json"))
    with pytest.raises(FileNotFoundError, match="no BOP scenes"):
        bop_split(out, train_split="train_pbr")
    with pytest.raises(ValueError, match="split must be"):
        BopPolarDataset(out, "all")
    with pytest.raises(ValueError, match="companions must be zoo names"):
        SceneConfig(companions=("spoon",))
