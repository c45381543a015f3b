"""scene_gt / scene_camera / scene_gt_info: unit handling, round trips, errors."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pppkit.io import (
    load_scene_camera,
    load_scene_gt,
    load_scene_gt_info,
    save_scene_camera,
    save_scene_gt,
    save_scene_gt_info,
)

R0 = Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_matrix()


def test_scene_gt_units(tmp_path):
    bop = tmp_path / "bop.json"
    bop.write_text(
        json.dumps({"3": [{"cam_R_m2c": R0.reshape(-1).tolist(), "cam_t_m2c": [10.0, -20.0, 650.0], "obj_id": 5}]})
    )
    gt = load_scene_gt(bop, unit="mm")
    assert list(gt) == [3] and gt[3][0]["obj_id"] == 5
    np.testing.assert_allclose(gt[3][0]["t"], [0.01, -0.02, 0.65])
    np.testing.assert_allclose(gt[3][0]["R"], R0)  # row-major
    # The same file read as the authors' metre layout keeps the numbers.
    np.testing.assert_allclose(load_scene_gt(bop, unit="m")[3][0]["t"], [10.0, -20.0, 650.0])
    for unit, factor in (("m", 1.0), ("mm", 1e3)):
        p = tmp_path / f"gt_{unit}.json"
        save_scene_gt(p, gt, unit=unit)
        assert json.loads(p.read_text())["3"][0]["cam_t_m2c"] == pytest.approx(
            [0.01 * factor, -0.02 * factor, 0.65 * factor]
        )
        back = load_scene_gt(p, unit=unit)
        np.testing.assert_allclose(back[3][0]["t"], gt[3][0]["t"], rtol=1e-15)
        np.testing.assert_allclose(back[3][0]["R"], R0)
    with pytest.raises(ValueError, match="unit"):
        load_scene_gt(bop, unit="cm")


@pytest.mark.parametrize(
    "entry, match",
    [
        ({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "obj_id": 1}, r"image 0\[0\] is missing key 'cam_t_m2c'"),
        ({"cam_R_m2c": [1, 0, 0], "cam_t_m2c": [0, 0, 1], "obj_id": 1}, r"image 0\[0\]\.cam_R_m2c must be 9 numbers"),
        ({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, None], "obj_id": 1}, r"cam_t_m2c"),
        (
            {"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 1], "obj_id": 1.5},
            r"obj_id must be an integer",
        ),
    ],
)
def test_scene_gt_errors(tmp_path, entry, match):
    p = tmp_path / "scene_gt.json"
    p.write_text(json.dumps({"0": [entry]}))
    with pytest.raises(ValueError, match=match) as err:
        load_scene_gt(p)
    assert str(p) in str(err.value)


def test_scene_camera(tmp_path):
    K = np.array([[351.45, 0.0, 303.65], [0.0, 351.48, 251.42], [0.0, 0.0, 1.0]])
    p = tmp_path / "scene_camera.json"
    save_scene_camera(
        p, {0: {"K": K, "depth_scale": 0.1, "R_w2c": R0, "t_w2c": np.array([0.1, 0.2, 0.3]), "elev": 45}, 1: {"K": K}}
    )
    raw = json.loads(p.read_text())
    assert raw["0"]["cam_t_w2c"] == pytest.approx([100.0, 200.0, 300.0]) and raw["0"]["elev"] == 45
    assert raw["1"]["depth_scale"] == 1.0
    cams = load_scene_camera(p)
    np.testing.assert_allclose(cams[0]["K"], K)
    np.testing.assert_allclose(cams[0]["t_w2c"], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(cams[0]["R_w2c"], R0)
    assert cams[0]["elev"] == 45 and cams[1]["depth_scale"] == 1.0 and "t_w2c" not in cams[1]
    p.write_text(json.dumps({"0": {"depth_scale": 1.0}}))
    with pytest.raises(ValueError, match="image 0 is missing key 'cam_K'"):
        load_scene_camera(p)


def test_scene_gt_info(tmp_path):
    p = tmp_path / "scene_gt_info.json"
    infos = {
        2: [
            {
                "bbox_obj": np.array([10, 20, 30, 40]),
                "bbox_visib": [10.5, 20, 30, 35],
                "px_count_all": 1200,
                "px_count_visib": 1000.0,
                "visib_fract": 0.8333,
            }
        ]
    }
    save_scene_gt_info(p, infos)
    raw = json.loads(p.read_text())["2"][0]
    assert raw["bbox_obj"] == [10, 20, 30, 40] and isinstance(raw["bbox_obj"][0], int)
    assert raw["bbox_visib"][0] == 10.5 and isinstance(raw["px_count_visib"], int)
    back = load_scene_gt_info(p)[2][0]
    np.testing.assert_allclose(back["bbox_visib"], [10.5, 20, 30, 35])
    assert back["px_count_all"] == 1200 and back["visib_fract"] == pytest.approx(0.8333)
    p.write_text(json.dumps({"0": [{"visib_fract": 1.0}]}))
    with pytest.raises(ValueError, match=r"image 0\[0\] is missing key 'bbox_obj'"):
        load_scene_gt_info(p)
    p.write_text(json.dumps({"0": [{"bbox_obj": [1, 2, 3]}]}))
    with pytest.raises(ValueError, match=r"bbox_obj must be 4 numbers"):
        load_scene_gt_info(p)
