"""Train / validation / test splits: disjoint, a pure function of (seed, object, frame id), stable as a dataset grows."""

import json
import shutil

import pytest

from pppkit.data import DEFAULT_CAMERA, PolarDataModule, PolarPoseDataset, load_split, make_split, write_dataset
from pppkit.data.splits import frame_uniform, split_validation, with_validation

CAM = DEFAULT_CAMERA.scaled(0.1)


@pytest.mark.parametrize("n", [0, 1, 2, 5, 40, 300])
def test_splits_are_disjoint_and_cover_every_frame(n):
    s = make_split(n, 0.3, seed=1, obj="cup", val_fraction=0.2)
    train, val, test = set(s["train"]), set(s["val"]), set(s["test"])
    assert not (train & val or train & test or val & test)
    assert train | val | test == set(range(n))
    assert all(s[k] == sorted(s[k]) for k in s)
    if n > 0:
        assert train | val  # at least one training frame
    if len(train | val) > 1:
        assert val and train  # at least one to validate, at least one to fit


def test_the_split_is_a_pure_function_of_seed_object_and_frame():
    s = make_split(200, 0.4, seed=3, obj="can", val_fraction=0.25)
    for im_id in range(200):
        u, v = frame_uniform(3, "can", im_id), frame_uniform(3, "can", im_id, 1)
        expected = "test" if u >= 0.4 else ("val" if v < 0.25 else "train")
        assert im_id in s[expected]
    assert make_split(200, 0.4, 3, "can", 0.25) == s
    assert make_split(200, 0.4, 4, "can", 0.25) != s and make_split(200, 0.4, 3, "cup", 0.25) != s
    assert 0.3 < len(s["train"] + s["val"]) / 200 < 0.5  # the fraction is the expected share


def test_growing_keeps_every_frame_in_its_split():
    small, large = (make_split(n, 0.3, seed=0, obj="cup", val_fraction=0.2) for n in (20, 30))
    for key in ("train", "val", "test"):
        assert set(small[key]) <= set(large[key]), key


def test_growing_a_rendered_dataset_from_20_to_30_frames_only_adds(tmp_path):
    """Issue 12, point 2: rendering 10 more frames moved frames 0 and 10 from train to test."""
    write_dataset(tmp_path, ["cup"], num_frames=20, train_fraction=0.3, val_fraction=0.2, camera=CAM, progress=False)
    before = load_split(tmp_path)
    write_dataset(tmp_path, ["cup"], num_frames=30, train_fraction=0.3, val_fraction=0.2, camera=CAM, progress=False)
    after = load_split(tmp_path)
    for key in ("train", "val", "test"):
        assert set(before[key]["cup"]) <= set(after[key]["cup"]), key
    ids = [i for key in ("train", "val", "test") for i in after[key]["cup"]]
    assert sorted(ids) == list(range(30)) and after["val"]["cup"]
    assert after["val_fraction"] == 0.2 and after["train_fraction"] == 0.3


def test_validation_is_derived_from_training_frames_when_split_json_has_none():
    data = {"train": {"cup": list(range(0, 40, 2))}, "test": {"cup": list(range(1, 40, 2))}, "seed": 5}
    snapshot = json.dumps(data)
    out = with_validation(data, 0.2)
    assert json.dumps(data) == snapshot  # the input is not modified
    fit, val = set(out["train"]["cup"]), set(out["val"]["cup"])
    assert val and fit and not fit & val and fit | val == set(data["train"]["cup"])
    assert out["test"] == data["test"]
    assert (out["train"]["cup"], out["val"]["cup"]) == split_validation(data["train"]["cup"], 0.2, 5, "cup")
    assert with_validation(out, 0.5) == out  # an existing "val" is kept
    with pytest.raises(ValueError, match="val_fraction"):
        split_validation([1, 2], 1.0, 0, "cup")
    with pytest.raises(ValueError, match="train fraction"):
        make_split(3, 1.5, 0, "cup")


def _ids(ds):
    return {(str(f["folder"]), f["im_id"]) for f in ds.frames}


def test_datamodule_validates_on_training_frames_never_on_test(small_dataset, tmp_path):
    dm = PolarDataModule(
        str(small_dataset), roi={"in_size": 32, "out_size": 8}, num_workers=0, test_min_visib_fract=0.0
    )
    dm.setup(None)
    train, val, test = (_ids(dm.datasets[k]) for k in ("train", "val", "test"))
    assert val and not val & test and not val & train
    everything = _ids(PolarPoseDataset(small_dataset, "all", in_size=32, out_size=8))
    assert train | val | test == everything
    # real data: a split.json without "val" -> validation frames derived from the training frames
    root = tmp_path / "real"
    shutil.copytree(small_dataset, root)
    data = json.loads((root / "split.json").read_text())
    written_train = {n: sorted(data["train"][n] + data["val"].pop(n)) for n in list(data["val"])}
    data["train"] = written_train
    del data["val"]
    (root / "split.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="no 'val' split"):
        PolarPoseDataset(root, "val", in_size=32, out_size=8)
    real = PolarDataModule(str(root), roi={"in_size": 32, "out_size": 8}, num_workers=0, test_min_visib_fract=0.0)
    real.setup(None)
    train, val, test = (_ids(real.datasets[k]) for k in ("train", "val", "test"))
    assert (
        val
        and not val & test
        and not val & train
        and train | val | test == _ids(PolarPoseDataset(root, "all", in_size=32, out_size=8))
    )


def test_validating_on_the_test_split_warns_loudly(small_dataset):
    with pytest.warns(UserWarning, match="TEST split"):
        dm = PolarDataModule(str(small_dataset), roi={"in_size": 32, "out_size": 8}, num_workers=0, val_split="test")
    dm.setup("validate")
    assert _ids(dm.datasets["val"]) <= _ids(PolarPoseDataset(small_dataset, "test", in_size=32, out_size=8))
    with pytest.raises(ValueError, match="val_split"):
        PolarDataModule(str(small_dataset), val_split="train")


def _regime(root, extra):
    kw = {"num_frames": 12, "train_fraction": 0.3, "val_fraction": 0.3, "camera": CAM, "progress": False}
    return write_dataset(root, ["cup"], extra_train_frames=extra, **kw)


def _datamodule(root, extra):
    dm = PolarDataModule(
        str(root), ["cup"], roi={"in_size": 16, "out_size": 4}, num_workers=0, extra_train_frames=extra
    )
    dm.setup(None)
    return {k: sorted(fr["im_id"] for fr in dm.datasets[k].frames) for k in ("train", "val", "test")}


def test_a_larger_training_set_keeps_the_test_and_validation_frames(tmp_path):
    from pppkit.data import EXTRA_TRAIN_START, load_fingerprint

    _regime(tmp_path / "base", 0)
    _regime(tmp_path / "more", 4)
    base, more = _datamodule(tmp_path / "base", 0), _datamodule(tmp_path / "more", 4)
    assert base["test"] == more["test"] and base["val"] == more["val"] and base["test"]
    extra = list(range(EXTRA_TRAIN_START, EXTRA_TRAIN_START + 4))
    assert set(more["train"]) == set(base["train"]) | set(extra) and set(base["train"]).isdisjoint(extra)
    assert load_split(tmp_path / "more")["extra_train"] == {"cup": extra}
    # the same content, frame by frame: the base frames' files are byte-identical, so is the fingerprint
    for sub in ("pol", "mask_visib", "gt_nocs_visib"):
        for path in sorted((tmp_path / "base" / "cup" / sub).iterdir()):
            assert path.read_bytes() == (tmp_path / "more" / "cup" / sub / path.name).read_bytes()
    assert load_fingerprint(tmp_path / "base") == load_fingerprint(tmp_path / "more")
    # a dataset's own base split (the "train" of split.json) never holds the extra frames
    assert load_split(tmp_path / "more")["train"] == load_split(tmp_path / "base")["train"]


def test_growing_the_training_set_renders_only_the_new_frames_and_serves_both_regimes(tmp_path):
    first = _regime(tmp_path, 0)
    assert (first["rendered"], first["skipped"]) == (12, 0)
    grown = _regime(tmp_path, 3)
    assert (grown["rendered"], grown["skipped"]) == (3, 12)  # the base frames are kept, not invalidated
    again = _regime(tmp_path, 0)  # the base regime asks again: nothing rendered, the extra frames stay listed
    assert (again["rendered"], again["skipped"]) == (0, 15)
    assert len(load_split(tmp_path)["extra_train"]["cup"]) == 3
    base, more = _datamodule(tmp_path, 0), _datamodule(tmp_path, 2)
    assert base["test"] == more["test"] and base["val"] == more["val"]
    assert set(more["train"]) - set(base["train"]) == {100000, 100001}
    with pytest.raises(ValueError, match=r"has 3 extra training frames on disk; render them first"):
        _datamodule(tmp_path, 5)


def test_extra_frames_are_checked():
    from pppkit.data import EXTRA_TRAIN_START, with_extra_train

    with pytest.raises(ValueError, match="extra_train_frames must be >= 0"):
        PolarDataModule("x", ["cup"], extra_train_frames=-1)
    with pytest.raises(ValueError, match="on-disk dataset"):
        PolarDataModule(None, ["cup"], extra_train_frames=2)
    with pytest.raises(ValueError, match="extra training frames"):
        make_split(EXTRA_TRAIN_START + 1, 0.1, 0, "cup")
    assert with_extra_train({"train": {"cup": [3]}, "test": {}}, 0) == {"train": {"cup": [3]}, "test": {}}


def test_extra_frames_are_added_to_the_named_objects_only():
    """A dataset whose objects have different numbers of extra frames serves each object's regime."""
    from pppkit.data import with_extra_train

    split = {"train": {"fork": [1], "bottle": [2]}, "test": {}, "extra_train": {"fork": [100000, 100001], "bottle": []}}
    out = with_extra_train(split, 2, ["fork"])
    assert out["train"] == {"fork": [1, 100000, 100001], "bottle": [2]}
    with pytest.raises(ValueError, match="'bottle' has 0 extra training frames"):
        with_extra_train(split, 2)  # every object of the split gets them
    assert split["train"] == {"fork": [1], "bottle": [2]}  # the input is not modified


def test_a_data_module_needs_the_extra_frames_of_its_own_objects_only(tmp_path):
    kw = {"num_frames": 12, "train_fraction": 0.3, "val_fraction": 0.3, "camera": CAM, "progress": False}
    write_dataset(tmp_path, ["cup", "can"], **kw)
    write_dataset(tmp_path, ["cup"], extra_train_frames=2, **kw)  # one object's larger regime in the same dataset
    dm = PolarDataModule(str(tmp_path), "cup", roi={"in_size": 16, "out_size": 4}, num_workers=0, extra_train_frames=2)
    dm.setup("fit")
    assert sum(fr["im_id"] >= 100000 for fr in dm.datasets["train"].frames) == 2
    every = PolarDataModule(
        str(tmp_path), None, roi={"in_size": 16, "out_size": 4}, num_workers=0, extra_train_frames=2
    )
    with pytest.raises(ValueError, match="'can' has 0 extra training frames"):
        every.setup("fit")
