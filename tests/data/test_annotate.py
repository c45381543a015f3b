"""Ground-truth maps from meshes and poses: deleting a simulated dataset's maps and rebuilding them
with annotate_dataset reproduces the simulator's; a broken pose convention fails the same check."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pppkit.data import (
    annotate_dataset,
    annotate_frame,
    compare_maps,
    load_annotation_models,
    read_image,
    write_dataset,
)
from pppkit.data.layout import MASK_VISIB_DIR, NOCS_DIR, NORMALS_DIR, decode_nocs, decode_normals
from pppkit.io import load_scene_camera, load_scene_gt, load_scene_gt_info
from pppkit.sim import DEFAULT_CAMERA

OBJECTS = ("cup", "can", "fork")
FRAMES = 2
# what a rebuild must reach (measured: IoU 1, no mismatching pixel, normals within 0.03 deg, NOCS exact)
BAND = 1  # pixels either side of the silhouette where masks may differ (a 2-pixel band)
MIN_IOU, NORMAL_P99_DEG, NOCS_P99 = 0.995, 0.1, 1e-3


def _maps(folder, im_id):
    name = f"{im_id:06d}.png"
    return {
        "mask_visib": read_image(folder / MASK_VISIB_DIR / name) > 0,
        "normals": decode_normals(read_image(folder / NORMALS_DIR / name)),
        "nocs": decode_nocs(read_image(folder / NOCS_DIR / name)),
    }


def _reproduces(stats):
    return (
        stats["iou"] >= MIN_IOU
        and stats["mismatch_outside_band"] == 0
        and stats["normal_p99_deg"] <= NORMAL_P99_DEG
        and stats["nocs_p99"] <= NOCS_P99
    )


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """A small render with clutter always in the line of sight (unannotated occluders), and its maps."""
    root = tmp_path_factory.mktemp("annotate") / "sim"
    write_dataset(
        root,
        list(OBJECTS),
        num_frames=FRAMES,
        seed=5,
        camera=DEFAULT_CAMERA.scaled(0.2),
        config={"num_clutter": [1, 2], "occluder_prob": 1.0, "noise": False},
        progress=False,
    )
    reference = {(o, i): _maps(root / o, i) for o in OBJECTS for i in range(FRAMES)}
    info = {o: load_scene_gt_info(root / o / "scene_gt_info.json") for o in OBJECTS}
    return root, reference, info


def _rebuild(rendered, tmp_path, **kwargs):
    src, reference, info = rendered
    root = tmp_path / "sim"
    shutil.copytree(src, root)
    for o in OBJECTS:
        for d in ("mask", MASK_VISIB_DIR, NORMALS_DIR, NOCS_DIR):
            shutil.rmtree(root / o / d)
        (root / o / "scene_gt_info.json").unlink()
    summary = annotate_dataset(root, progress=False, **kwargs)
    stats = {(o, i): compare_maps(reference[o, i], _maps(root / o, i), BAND) for o in OBJECTS for i in range(FRAMES)}
    return root, summary, stats


def test_rebuild_with_depth_reproduces_the_simulators_maps(rendered, tmp_path):
    root, summary, stats = _rebuild(rendered, tmp_path, use_depth=True, depth_tolerance=0.001)
    assert summary["annotated"] == len(OBJECTS) * FRAMES and summary["skipped"] == 0
    bad = {k: v for k, v in stats.items() if not _reproduces(v)}
    assert not bad, bad
    # scene_gt_info: the simulator's boxes and counts
    for o in OBJECTS:
        got, want = load_scene_gt_info(root / o / "scene_gt_info.json"), rendered[2][o]
        for i in range(FRAMES):
            for key in ("bbox_obj", "bbox_visib", "px_count_all", "px_count_visib"):
                np.testing.assert_array_equal(got[i][0][key], want[i][0][key], err_msg=f"{o} {i} {key}")
            assert got[i][0]["visib_fract"] == pytest.approx(want[i][0]["visib_fract"])


def test_without_depth_the_unannotated_occluders_stay_in_the_masks(rendered, tmp_path):
    """Meshes and poses alone cannot know the clutter: the rebuilt masks cover it (why use_depth exists)."""
    _, _, stats = _rebuild(rendered, tmp_path)
    assert any(v["mismatch_outside_band"] > 0 for v in stats.values())
    occluded = [k for k, v in rendered[2].items() for i in range(FRAMES) if v[i][0]["visib_fract"] < 0.999]
    assert occluded, "the render must have occluded targets for this test to mean anything"


def _frame_check(root, name, im_id, transform):
    gt = load_scene_gt(root / name / "scene_gt.json", unit="m")[im_id]
    cam = load_scene_camera(root / name / "scene_camera.json")[im_id]
    models = load_annotation_models(root / "models", [g["obj_id"] for g in gt])
    depth = read_image(root / name / "depth" / f"{im_id:06d}.png") * cam["depth_scale"] / 1000.0
    instances = [transform(g) for g in gt]
    (maps,) = annotate_frame(models, instances, cam["K"], depth.shape, depth, 0.001)
    rebuilt = {"mask_visib": maps.mask_visib, "normals": maps.normals, "nocs": maps.nocs}
    return compare_maps(_maps(root / name, im_id), rebuilt, BAND)


@pytest.mark.parametrize(
    ("broken", "transform"),
    [
        ("right", lambda g: g),
        ("transposed R", lambda g: {**g, "R": g["R"].T}),
        ("t in mm read as m", lambda g: {**g, "t": g["t"] * 1000.0}),
        ("t in m read as mm", lambda g: {**g, "t": g["t"] / 1000.0}),
    ],
)
def test_a_broken_pose_convention_fails_the_check(rendered, broken, transform):
    root = rendered[0]
    passes = [_reproduces(_frame_check(root, o, i, transform)) for o in OBJECTS for i in range(FRAMES)]
    if broken == "right":
        assert all(passes)
    else:
        assert not any(passes), broken


def test_refuses_maps_it_did_not_write_then_resumes(rendered, tmp_path):
    root = tmp_path / "sim"
    shutil.copytree(rendered[0], root)
    with pytest.raises(FileExistsError, match="not written by pppkit-annotate"):
        annotate_dataset(root, progress=False)
    first = annotate_dataset(root, progress=False, overwrite=True)
    assert first["annotated"] == len(OBJECTS) * FRAMES
    again = annotate_dataset(root, progress=False)  # its own files: no overwrite needed, nothing to do
    assert (again["annotated"], again["skipped"]) == (0, len(OBJECTS) * FRAMES)
    # a corrected pose re-annotates that frame only (the record's key covers the poses)
    path = root / "cup" / "scene_gt.json"
    data = json.loads(path.read_text())
    data["1"][0]["cam_t_m2c"][0] += 0.01
    path.write_text(json.dumps(data))
    third = annotate_dataset(root, progress=False)
    assert (third["annotated"], third["skipped"]) == (1, len(OBJECTS) * FRAMES - 1)
    record = json.loads((root / "cup" / ".annotate" / "000001.json").read_text())
    assert record["state"] == "done" and "mask_visib/000001.png" in record["files"]
