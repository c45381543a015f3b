"""BOP detection files: the challenge's JSON list read by image, sorted by score, errors named."""

import json

import numpy as np
import pytest

from pppkit.io import best_detection, load_bop_detections, save_bop_detections


def test_read_groups_by_image_and_sorts_by_score(tmp_path):
    p = tmp_path / "dets.json"
    # as the challenge files hold them (extra keys kept, time per image)
    p.write_text(
        json.dumps(
            [
                {
                    "scene_id": 48,
                    "image_id": 1,
                    "category_id": 2,
                    "bbox": [10.5, 20, 30, 40],
                    "score": 0.3,
                    "time": 0.2,
                    "segmentation": {"counts": "x"},
                },
                {"scene_id": 48, "image_id": 1, "category_id": 2, "bbox": [11, 21, 30, 40], "score": 0.8, "time": 0.2},
                {"scene_id": 48, "image_id": 1, "category_id": 5, "bbox": [0, 0, 3, 3], "score": 0.9, "time": 0.2},
                {"scene_id": 49, "image_id": 1, "category_id": 2, "bbox": [1, 1, 3, 3], "score": 0.1},
            ]
        )
    )
    dets = load_bop_detections(p)
    assert list(dets) == [(48, 1), (49, 1)]
    assert [d["score"] for d in dets[(48, 1)]] == [0.9, 0.8, 0.3]
    assert dets[(48, 1)][2]["segmentation"] == {"counts": "x"} and dets[(49, 1)][0]["time"] == -1.0
    np.testing.assert_array_equal(best_detection(dets, 48, 1, 2), [11, 21, 30, 40])
    assert best_detection(dets, 48, 1, 7) is None and best_detection(dets, 50, 1, 2) is None
    save_bop_detections(
        tmp_path / "back.json",
        [{"scene_id": s, "image_id": i, "category_id": d["obj_id"], **d} for (s, i), ds in dets.items() for d in ds],
    )
    again = load_bop_detections(tmp_path / "back.json")
    assert {k: [(d["obj_id"], d["bbox"].tolist(), d["score"]) for d in v] for k, v in again.items()} == {
        k: [(d["obj_id"], d["bbox"].tolist(), d["score"]) for d in v] for k, v in dets.items()
    }


def test_errors_name_the_file_and_entry(tmp_path):
    p = tmp_path / "d.json"
    p.write_text(json.dumps({"scene_id": 1}))
    with pytest.raises(ValueError, match="expected a JSON list"):
        load_bop_detections(p)
    p.write_text(json.dumps([{"scene_id": 1, "image_id": 2, "category_id": 3, "bbox": [1, 2, 3], "score": 1}]))
    with pytest.raises(ValueError, match=r"detection 0.bbox must be 4 numbers"):
        load_bop_detections(p)
    p.write_text(json.dumps([{"scene_id": 1, "image_id": 2, "bbox": [1, 2, 3, 4], "score": 1}]))
    with pytest.raises(ValueError, match="detection 0 is missing key 'category_id'"):
        load_bop_detections(p)
