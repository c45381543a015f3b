import json
import os

import numpy as np
import pytest

from pppkit.data import (
    DEFAULT_CAMERA,
    PolarPoseDataset,
    SceneConfig,
    decode_nocs,
    decode_normals,
    encode_nocs,
    encode_normals,
    get_object,
    load_split,
    make_split,
    read_image,
    render_frame,
    write_dataset,
)
from pppkit.data import writer as writer_mod
from pppkit.io import (
    load_models_info,
    load_scene_camera,
    load_scene_gt,
    load_scene_gt_info,
)

CAM = DEFAULT_CAMERA.scaled(0.3)


def test_layout_round_trip(small_dataset):
    root = small_dataset
    for name in ("cup", "can"):
        folder = root / name
        for sub in (
            "pol",
            "mask_visib",
            "gt_normals_visib",
            "gt_nocs_visib",
            "mask",
            "depth",
        ):
            assert (folder / sub).is_dir()
        assert len(list((folder / "pol").glob("*.png"))) == 4 * 5
        gt = load_scene_gt(folder / "scene_gt.json", unit="m")
        info = load_scene_gt_info(folder / "scene_gt_info.json")
        cams = load_scene_camera(folder / "scene_camera.json")
        obj = get_object(name)
        for im_id in range(5):
            frame = render_frame(obj, seed=(3, obj.obj_id, im_id), camera=CAM)
            quad = np.stack([read_image(folder / "pol" / f"{im_id:06d}_{a}.png") for a in (0, 45, 90, 135)])
            assert quad.dtype == np.uint8
            assert np.array_equal(quad.transpose(0, 3, 1, 2), np.round(frame.quad * 255).astype(np.uint8))
            assert np.array_equal(
                read_image(folder / "mask_visib" / f"{im_id:06d}.png") > 0,
                frame.mask_visib,
            )
            assert np.array_equal(read_image(folder / "mask" / f"{im_id:06d}.png") > 0, frame.mask)
            m = frame.mask_visib
            n = decode_normals(read_image(folder / "gt_normals_visib" / f"{im_id:06d}.png"))
            assert np.abs(n[:, m] - frame.normals[:, m]).max() < 1e-4
            assert (n[:, ~m] == 0).all()
            nocs = decode_nocs(read_image(folder / "gt_nocs_visib" / f"{im_id:06d}.png"))
            assert np.abs(nocs[:, m] - frame.nocs[:, m]).max() < 1.0 / 65535
            depth = read_image(folder / "depth" / f"{im_id:06d}.png") * cams[im_id]["depth_scale"] / 1000.0
            assert np.abs(depth - frame.depth).max() < 1e-4
            assert np.allclose(gt[im_id][0]["R"], frame.R) and np.allclose(gt[im_id][0]["t"], frame.t)
            assert gt[im_id][0]["obj_id"] == obj.obj_id
            assert np.allclose(cams[im_id]["K"], frame.K)
            assert info[im_id][0]["bbox_visib"].tolist() == frame.bbox_visib.tolist()
            assert info[im_id][0]["visib_fract"] == pytest.approx(frame.visib_fract)
    infos = load_models_info(root / "models" / "models_info.json")
    assert set(infos) == {1, 3}
    assert not infos[3].get("symmetries_continuous")  # the can's label breaks its symmetry
    assert np.allclose(infos[1]["extents"], get_object("cup").extents, atol=1e-6)
    assert infos[3]["eta"] == 1.35
    split = load_split(root)
    for name in ("cup", "can"):
        expected = make_split(5, 0.4, 3, name, 0.1)
        assert {k: split[k][name] for k in ("train", "val", "test")} == expected
        assert sorted(split["train"][name] + split["val"][name] + split["test"][name]) == list(range(5))


def test_dataset_reads_what_was_written(small_dataset):
    ds = PolarPoseDataset(small_dataset, "all", in_size=32, out_size=8)
    assert len(ds) == 10
    data = ds.load_frame(0)
    fr = ds.frames[0]
    obj = get_object(fr["folder"].name)
    frame = render_frame(obj, seed=(3, obj.obj_id, fr["im_id"]), camera=CAM)
    assert np.array_equal(data["quad"], frame.quad)  # 8-bit values read back exactly
    assert np.array_equal(data["mask_visib"], frame.mask_visib)
    split = load_split(small_dataset)
    for key in ("train", "val", "test"):
        n = sum(len(ids) for ids in split[key].values())
        assert len(PolarPoseDataset(small_dataset, key, in_size=32, out_size=8)) == n
    assert len(PolarPoseDataset(small_dataset, "test", ["cup"], in_size=32, out_size=8)) == len(split["test"]["cup"])


def test_16bit_images(tmp_path):
    write_dataset(
        tmp_path,
        ["knife"],
        num_frames=1,
        camera=CAM,
        config={"bits": 16},
        progress=False,
    )
    img = read_image(tmp_path / "knife" / "pol" / "000000_45.png")
    assert img.dtype == np.uint16
    frame = render_frame(get_object("knife"), seed=(0, 5, 0), camera=CAM, config=SceneConfig(bits=16))
    ds = PolarPoseDataset(tmp_path, "all", in_size=32, out_size=8)
    assert np.allclose(ds.load_frame(0)["quad"], frame.quad, atol=1e-7)


def test_encodings_round_trip():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(3, 4, 5))
    n /= np.linalg.norm(n, axis=0)
    m = rng.random((4, 5)) > 0.3
    dec = decode_normals(encode_normals(n, m))
    assert np.abs(dec[:, m] - n[:, m]).max() < 1e-4 and (dec[:, ~m] == 0).all()
    x = rng.random((3, 4, 5))
    assert np.abs(decode_nocs(encode_nocs(x, m))[:, m] - x[:, m]).max() <= 0.5 / 65535 + 1e-9
    # OpenCV's channel order is the same encoding reversed; values round half up and clip
    assert np.array_equal(encode_normals(n, m, bgr=True), encode_normals(n, m)[..., ::-1])
    edge = np.zeros((3, 1, 3))
    edge[:, 0] = [[2.0, -1.0, 0.5 / 65535], [-3.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert encode_nocs(edge, np.ones((1, 3), bool))[0].tolist() == [[65535, 0, 0], [0, 65535, 0], [1, 0, 65535]]
    # 8-bit encodings (real data) decode too
    dec8 = decode_normals((encode_normals(n, m) // 257).astype(np.uint8))
    assert np.degrees(np.arccos(np.clip((dec8[:, m] * n[:, m]).sum(0), -1, 1))).max() < 1.0


def test_in_process_render_keeps_the_callers_torch_threads(tmp_path):
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        write_dataset(tmp_path, ["can"], num_frames=1, camera=CAM, progress=False)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_corrupt_png_names_file(small_dataset, tmp_path):
    root = _copy(small_dataset, tmp_path / "ds")
    bad = root / "cup" / "pol" / "000001_90.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    ds = PolarPoseDataset(root, "all", ["cup"], in_size=32, out_size=8)
    index = next(i for i, f in enumerate(ds.frames) if f["im_id"] == 1)
    with pytest.raises(ValueError, match="000001_90.png"):
        ds[index]
    os.remove(root / "cup" / "gt_nocs_visib" / "000002.png")
    index = next(i for i, f in enumerate(ds.frames) if f["im_id"] == 2)
    with pytest.raises(FileNotFoundError, match="gt_nocs_visib/000002.png"):
        ds[index]


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_a_frame_with_non_finite_pixels_is_an_error_naming_the_file(small_dataset, tmp_path, value):
    import cv2

    root = _copy(small_dataset, tmp_path / "ds")
    bad = root / "cup" / "pol" / "000001_45.png"
    img = read_image(bad).astype(np.float32) / 255.0  # a float image (e.g. a user's HDR frame)
    img[3:7, 5:9] = value  # 16 bad pixels
    tiff = tmp_path / "frame.tiff"
    assert cv2.imwrite(str(tiff), img[..., ::-1])
    os.replace(tiff, bad)  # OpenCV decodes by content, not by name
    ds = PolarPoseDataset(root, "all", ["cup"], in_size=32, out_size=8)
    index = next(i for i, f in enumerate(ds.frames) if f["im_id"] == 1)
    with pytest.raises(
        ValueError, match=r"000001_45.png: 16 pixels are NaN or infinite \(the first at row 3, column 5\)"
    ):
        ds[index]


def test_missing_key_names_file(small_dataset, tmp_path):
    root = _copy(small_dataset, tmp_path / "ds")
    path = root / "can" / "scene_gt.json"
    data = json.loads(path.read_text())
    del data["3"][0]["cam_t_m2c"]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"scene_gt.json.*cam_t_m2c"):
        PolarPoseDataset(root, "all", ["can"])
    with pytest.raises(FileNotFoundError, match="split.json"):
        os.remove(root / "split.json")
        PolarPoseDataset(root, "train", ["cup"])
    with pytest.raises(FileNotFoundError, match="pred_bbox.json"):
        PolarPoseDataset(root, "all", ["cup"], bbox="pred")
    # a split id that scene_gt.json lacks
    split = {"train": {"cup": [0, 99]}, "test": {"cup": [1]}}
    (root / "split.json").write_text(json.dumps(split))
    with pytest.raises(ValueError, match="image id 99"):
        PolarPoseDataset(root, "train", ["cup"])


def test_pred_bbox(small_dataset, tmp_path):
    root = _copy(small_dataset, tmp_path / "ds")
    preds = {
        str(i): [
            {"bbox": [10, 12, 20, 22], "score": 0.2},
            {"bbox": [30, 32, 40, 42], "score": 0.9},
        ]
        for i in range(5)
    }
    (root / "cup" / "pred_bbox.json").write_text(json.dumps(preds))
    ds = PolarPoseDataset(root, "test", ["cup"], bbox="pred", in_size=32, out_size=8)
    s = ds[0]
    assert s["roi_center"].tolist() == [50.0, 53.0] and s["roi_size"].item() == pytest.approx(1.5 * 42)


class _Interrupt(Exception):
    pass


def test_interrupted_render_resumes_without_duplicates(tmp_path, monkeypatch):
    ref = tmp_path / "ref"
    write_dataset(ref, ["fork"], num_frames=4, camera=CAM, progress=False)
    out = tmp_path / "out"
    original = writer_mod.write_frame
    calls = {"n": 0}

    def dying_write_frame(folder, im_id, frame, **kw):
        calls["n"] += 1
        if calls["n"] == 3:  # die in the middle of the third frame, after some of its files
            original(folder, im_id, frame, **kw)
            os.remove(folder / "gt_nocs_visib" / f"{im_id:06d}.png")
            raise _Interrupt
        return original(folder, im_id, frame, **kw)

    monkeypatch.setattr(writer_mod, "write_frame", dying_write_frame)
    with pytest.raises(_Interrupt):
        write_dataset(out, ["fork"], num_frames=4, camera=CAM, progress=False)
    monkeypatch.setattr(writer_mod, "write_frame", original)
    assert not (out / "fork" / "scene_gt.json").exists()  # nothing merged from an unfinished run
    summary = write_dataset(out, ["fork"], num_frames=4, camera=CAM, progress=False)
    assert summary["rendered"] == 2 and summary["skipped"] == 2
    again = write_dataset(out, ["fork"], num_frames=4, camera=CAM, progress=False)
    assert again["rendered"] == 0 and again["skipped"] == 4
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    ref_files = sorted(p.relative_to(ref).as_posix() for p in ref.rglob("*") if p.is_file())
    assert files == ref_files  # no duplicates, no temporary files
    assert not [f for f in files if ".tmp" in f]
    for f in files:
        if f.endswith(".png"):
            assert (out / f).read_bytes() == (ref / f).read_bytes(), f
    assert load_scene_gt(out / "fork" / "scene_gt.json").keys() == {0, 1, 2, 3}


def test_parallel_workers_match_serial(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    write_dataset(a, ["cup"], num_frames=3, camera=CAM, workers=0, progress=False)
    write_dataset(b, ["cup"], num_frames=3, camera=CAM, workers=2, progress=False)
    for p in sorted((a / "cup" / "pol").glob("*.png")):
        assert p.read_bytes() == (b / "cup" / "pol" / p.name).read_bytes()
    assert (a / "cup" / "scene_gt.json").read_text() == (b / "cup" / "scene_gt.json").read_text()


def test_empty_boxes_and_low_visibility_are_skipped_loudly(small_dataset, tmp_path):
    root = _copy(small_dataset, tmp_path / "ds")
    path = root / "cup" / "scene_gt_info.json"
    data = json.loads(path.read_text())
    data["2"][0]["bbox_visib"] = [-1, -1, -1, -1]
    data["2"][0]["visib_fract"] = 0.0
    path.write_text(json.dumps(data))
    with pytest.warns(UserWarning, match="skipped 1"):
        ds = PolarPoseDataset(root, "all", ["cup"], in_size=32, out_size=8)
    assert len(ds) == 4 and ds.skipped == [(str(root / "cup"), 2, 0)]
    with pytest.warns(UserWarning, match="visib_fract < 1.01"):
        assert len(PolarPoseDataset(root, "all", ["cup"], min_visib_fract=1.01)) == 0


def test_second_call_adds_objects(tmp_path):
    write_dataset(tmp_path, ["cup"], num_frames=2, camera=CAM, progress=False)
    write_dataset(tmp_path, ["knife"], num_frames=3, camera=CAM, progress=False)
    assert set(load_models_info(tmp_path / "models" / "models_info.json")) == {1, 5}
    split = load_split(tmp_path)
    assert set(split["train"]) == {"cup", "knife"} and len(split["test"]["knife"]) == 2
    assert len(PolarPoseDataset(tmp_path, "all", in_size=32, out_size=8)) == 5


def test_datamodule_evaluates_the_instances_bop_evaluates(small_dataset, tmp_path):
    from pppkit.data import PolarDataModule, load_split

    root = _copy(small_dataset, tmp_path / "ds")
    split = load_split(root)
    test_id, train_id, val_id = (split[k]["cup"][0] for k in ("test", "train", "val"))
    path = root / "cup" / "scene_gt_info.json"
    data = json.loads(path.read_text())
    for im_id in (test_id, train_id, val_id):
        data[str(im_id)][0]["visib_fract"] = 0.05  # below BOP's visib_gt_min
    path.write_text(json.dumps(data))
    dm = PolarDataModule(root, ["cup"], roi={"in_size": 32, "out_size": 8}, num_workers=0)
    with pytest.warns(UserWarning, match="visib_fract < 0.1"):
        dm.setup("test")
    test_ids = [f["im_id"] for f in dm.datasets["test"].frames]
    assert test_id not in test_ids and len(test_ids) == len(split["test"]["cup"]) - 1
    with pytest.warns(UserWarning, match="visib_fract < 0.1"):  # validation leaves it out too
        dm.setup("fit")  # training keeps every instance
    assert train_id in [f["im_id"] for f in dm.datasets["train"].frames]
    assert val_id not in [f["im_id"] for f in dm.datasets["val"].frames]
    everything = PolarDataModule(
        root, ["cup"], roi={"in_size": 32, "out_size": 8}, num_workers=0, test_min_visib_fract=0.0
    )
    everything.setup("test")
    assert len(everything.datasets["test"]) == len(split["test"]["cup"])
