"""BOP round trip: pppkit's simulated dataset -> BOP layout (mm, per-instance masks, models) -> read back;
BOP detection files as test boxes beside pred_bbox.json."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import trimesh

from pppkit.data import BOP_TARGETS, PolarPoseDataset, load_bop_scene, load_split, read_image, write_bop_dataset
from pppkit.io import (
    bop_rows,
    load_scene_camera,
    load_scene_gt,
    load_scene_gt_info,
    save_bop_detections,
    write_bop_results,
)
from pppkit.sim import get_object


@pytest.fixture(scope="module")
def bop(small_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("bop") / "pppsim"
    summary = write_bop_dataset(small_dataset, out, splits=("train", "test"))
    return small_dataset, out, summary


def test_round_trip_gives_back_poses_cameras_masks_boxes(bop):
    src, out, summary = bop
    split = load_split(src)
    checked = 0
    for name_split in ("train", "test"):
        for name, ids in split[name_split].items():
            gt = load_scene_gt(src / name / "scene_gt.json", unit="m")
            info = load_scene_gt_info(src / name / "scene_gt_info.json")
            cams = load_scene_camera(src / name / "scene_camera.json")
            obj_id = gt[ids[0]][0]["obj_id"]
            assert summary["scenes"][name_split][name] == obj_id  # scene_id = obj_id
            back = load_bop_scene(out / name_split / f"{obj_id:06d}")
            assert sorted(back) == sorted(ids)
            for im_id in ids:
                (o,) = back[im_id]["objects"]
                assert o["obj_id"] == obj_id
                np.testing.assert_allclose(o["R"], gt[im_id][0]["R"], rtol=0, atol=1e-15)
                np.testing.assert_allclose(o["t"], gt[im_id][0]["t"], rtol=1e-14, atol=0)
                np.testing.assert_array_equal(back[im_id]["K"], cams[im_id]["K"])
                for key in ("bbox_obj", "bbox_visib"):
                    np.testing.assert_array_equal(o[key], info[im_id][0][key])
                assert (
                    o["visib_fract"] == info[im_id][0]["visib_fract"]
                    and o["px_count_visib"] == info[im_id][0]["px_count_visib"]
                )
                for kind in ("mask", "mask_visib"):
                    np.testing.assert_array_equal(o[kind], read_image(src / name / kind / f"{im_id:06d}.png") > 0)
                assert o["mask_visib"].sum() == o["px_count_visib"]
                checked += 1
    assert checked == summary["images"] == sum(len(v) for s in ("train", "test") for v in split[s].values())


def test_files_are_in_bop_units_and_names(bop):
    src, out, _ = bop
    split = load_split(src)
    name, ids = next(iter(split["test"].items()))
    obj = get_object(name)
    scene = out / "test" / f"{obj.obj_id:06d}"
    im_id = ids[0]
    # scene_gt.json: millimetres, read as plain JSON (not through pppkit's reader)
    raw = json.loads((scene / "scene_gt.json").read_text())[str(im_id)][0]
    t_m = load_scene_gt(src / name / "scene_gt.json", unit="m")[im_id][0]["t"]
    np.testing.assert_allclose(raw["cam_t_m2c"], t_m * 1000.0, rtol=1e-12)
    cam = json.loads((scene / "scene_camera.json").read_text())[str(im_id)]
    assert len(cam["cam_K"]) == 9 and cam["depth_scale"] == 0.1
    # per-instance masks, rgb = mean of the four polarised images
    assert (scene / "mask_visib" / f"{im_id:06d}_000000.png").is_file() and (
        scene / "mask" / f"{im_id:06d}_000000.png"
    ).is_file()
    pol = np.stack(
        [read_image(src / name / "pol" / f"{im_id:06d}_{a}.png").astype(np.float64) for a in ("0", "45", "90", "135")]
    )
    rgb = read_image(scene / "rgb" / f"{im_id:06d}.png")
    assert rgb.dtype == read_image(src / name / "pol" / f"{im_id:06d}_0.png").dtype
    np.testing.assert_array_equal(rgb, np.round(pol.mean(0)).astype(rgb.dtype))
    assert (scene / "pol" / f"{im_id:06d}_135.png").is_file() and (scene / "depth" / f"{im_id:06d}.png").is_file()
    # models: models_info in mm, PLY vertices in mm (the model's extents x 1000), models_eval the same
    info = json.loads((out / "models" / "models_info.json").read_text())[str(obj.obj_id)]
    assert info["diameter"] == pytest.approx(obj.info["diameter"] * 1000.0, rel=1e-9)
    mesh = trimesh.load(out / "models" / f"obj_{obj.obj_id:06d}.ply", process=False)
    np.testing.assert_allclose(mesh.extents, np.asarray(obj.extents) * 1000.0, rtol=1e-5)
    assert (out / "models_eval" / f"obj_{obj.obj_id:06d}.ply").read_bytes() == (
        out / "models" / f"obj_{obj.obj_id:06d}.ply"
    ).read_bytes()
    camera = json.loads((out / "camera.json").read_text())
    assert (camera["width"], camera["height"]) == rgb.shape[1::-1] and camera["fx"] == cam["cam_K"][0]


def test_results_csv_names_the_written_targets(bop, tmp_path):
    # pppkit-eval's rows (scene_id = obj_id, im_id) are exactly the BOP targets of the written test split
    src, out, summary = bop
    targets = json.loads((out / BOP_TARGETS).read_text())
    assert len(targets) == summary["targets"] == sum(len(v) for v in load_split(src)["test"].values())
    ds = PolarPoseDataset(src, "test", in_size=32, out_size=8)
    f = ds.frames
    rows = bop_rows(
        [x["scene_id"] for x in f],
        [x["im_id"] for x in f],
        [x["obj_id"] for x in f],
        np.stack([x["R"] for x in f]),
        np.stack([x["t"] for x in f]),
    )
    write_bop_results(tmp_path / "pppnet-patch_pppsim-test.csv", rows)
    assert {(r["scene_id"], r["im_id"], r["obj_id"]) for r in rows} == {
        (t["scene_id"], t["im_id"], t["obj_id"]) for t in targets
    }
    for r in rows:  # and the BOP scene of each row holds that pose
        (o,) = load_bop_scene(out / "test" / f"{r['scene_id']:06d}", masks=False)[r["im_id"]]["objects"]
        np.testing.assert_allclose(o["t"], r["t"], rtol=1e-12)


def test_writer_errors(small_dataset, tmp_path):
    with pytest.raises(ValueError, match="splits: 'validation'"):
        write_bop_dataset(small_dataset, tmp_path / "a", splits=("validation",))
    with pytest.raises(ValueError, match="objects: 'knife'"):
        write_bop_dataset(small_dataset, tmp_path / "b", objects=["knife"])


# ---- BOP detections as test boxes ---------------------------------------------------------------


def test_bop_detections_give_the_test_boxes(small_dataset, tmp_path):
    gt_ds = PolarPoseDataset(small_dataset, "test", in_size=32, out_size=8)
    dets, expected = [], []
    for k, f in enumerate(gt_ds.frames):
        box = f["bbox"] + np.array([1.0 + k, -2.0, 3.0, 1.0])
        expected.append(box)
        base = {"scene_id": f["obj_id"], "image_id": f["im_id"], "time": 0.1}
        dets += [
            {**base, "category_id": f["obj_id"], "bbox": box.tolist(), "score": 0.9},
            {**base, "category_id": f["obj_id"], "bbox": [0, 0, 5, 5], "score": 0.2},  # a weaker one
            {**base, "category_id": f["obj_id"] + 10, "bbox": [0, 0, 7, 7], "score": 0.99},  # another object
        ]
    path = tmp_path / "cnos_sim-test.json"
    save_bop_detections(path, dets[::-1])  # order in the file does not matter
    ds = PolarPoseDataset(small_dataset, "test", in_size=32, out_size=8, bbox="pred", detections=path)
    assert [(f["obj_id"], f["im_id"]) for f in ds.frames] == [(f["obj_id"], f["im_id"]) for f in gt_ds.frames]
    for f, box in zip(ds.frames, expected):
        np.testing.assert_array_equal(f["bbox"], box)
    # the same boxes through the folders' pred_bbox.json give the same samples
    pred_root = tmp_path / "copy"
    shutil.copytree(small_dataset, pred_root)
    for name in load_split(pred_root)["test"]:
        ids = {f["im_id"]: b.tolist() for f, b in zip(gt_ds.frames, expected) if f["folder"].name == name}
        (pred_root / name / "pred_bbox.json").write_text(json.dumps(ids))
    via_json = PolarPoseDataset(pred_root, "test", in_size=32, out_size=8, bbox="pred")
    for a, b in zip(via_json.frames, ds.frames):
        np.testing.assert_array_equal(a["bbox"], b["bbox"])
    np.testing.assert_array_equal(via_json[0]["quad"].numpy(), ds[0]["quad"].numpy())


def test_bop_detections_errors_and_datamodule(small_dataset, tmp_path):
    from pppkit.data import PolarDataModule

    gt_ds = PolarPoseDataset(small_dataset, "test", in_size=32, out_size=8)
    dets = [
        {
            "scene_id": f["obj_id"],
            "image_id": f["im_id"],
            "category_id": f["obj_id"],
            "bbox": [1, 2, 30 + k, 40],
            "score": 1,
        }
        for k, f in enumerate(gt_ds.frames)
    ]
    path = tmp_path / "dets.json"
    save_bop_detections(path, dets)
    dm = PolarDataModule(
        str(small_dataset),
        roi={"in_size": 32, "out_size": 8},
        num_workers=0,
        test_bbox="pred",
        test_detections=str(path),
        test_min_visib_fract=0.0,
    )
    dm.setup("test")
    assert [f["bbox"].tolist() for f in dm.datasets["test"].frames] == [d["bbox"] for d in dets]
    save_bop_detections(path, dets[1:])
    f0 = gt_ds.frames[0]
    with pytest.raises(
        ValueError, match=f"no detection of object {f0['obj_id']} in scene {f0['obj_id']}, image {f0['im_id']}"
    ):
        PolarPoseDataset(small_dataset, "test", in_size=32, out_size=8, bbox="pred", detections=path)
    with pytest.raises(ValueError, match="pass bbox='pred'"):
        PolarPoseDataset(small_dataset, "test", in_size=32, out_size=8, detections=path)


def test_command_line_writes_the_test_split(small_dataset, tmp_path, capsys):
    from pppkit.data.bop import main

    main([str(small_dataset), str(tmp_path / "sim"), "--objects", "can"])
    summary = json.loads(capsys.readouterr().out)
    assert summary["scenes"] == {"test": {"can": 3}} and summary["targets"] == len(
        load_split(small_dataset)["test"]["can"]
    )
    assert sorted(p.name for p in (tmp_path / "sim" / "test").iterdir()) == ["000003"]
