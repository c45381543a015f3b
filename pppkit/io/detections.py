"""BOP detection files (the challenge's default 2D detections): a JSON list of
``{"scene_id", "image_id", "category_id", "bbox": [x, y, w, h], "score", "time"}``."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ._json import PathLike, get_key, integer, number, numbers, read_json, to_list, write_json

__all__ = ["best_detection", "load_bop_detections", "save_bop_detections"]


def load_bop_detections(path: PathLike) -> dict[tuple[int, int], list[dict[str, Any]]]:
    """Read a BOP detections JSON, grouped by image and sorted by decreasing score.

    ``category_id`` is the BOP object id; ``bbox`` is ``[x, y, w, h]`` in pixels; ``time`` (seconds
    per image, -1 when absent) and any extra key (e.g. ``segmentation``) are kept.

    Returns:
        ``{(scene_id, image_id): [{"obj_id": int, "bbox": (4,) float64, "score": float, "time": float, ...}]}``.

    Raises:
        ValueError: not a list, or an entry with a missing / malformed key (file and entry index named).

    Example:
        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "dets.json")
        >>> save_bop_detections(p, [{"scene_id": 1, "image_id": 4, "category_id": 1, "bbox": [10, 20, 30, 40], "score": 0.5, "time": 0.1},
        ...                         {"scene_id": 1, "image_id": 4, "category_id": 1, "bbox": [12, 20, 30, 40], "score": 0.9, "time": 0.1}])
        >>> dets = load_bop_detections(p)[(1, 4)]
        >>> [d["score"] for d in dets], dets[0]["bbox"].tolist()
        ([0.9, 0.5], [12.0, 20.0, 30.0, 40.0])
    """
    data = read_json(path)
    if not isinstance(data, list):
        raise ValueError(f"{path}: expected a JSON list of detections, got {type(data).__name__}")
    out: dict[tuple[int, int], list[dict[str, Any]]] = {}
    for i, det in enumerate(data):
        where = f"detection {i}"
        scene_id = integer(get_key(det, "scene_id", path, where), path, f"{where}.scene_id")
        im_id = integer(get_key(det, "image_id", path, where), path, f"{where}.image_id")
        entry = {
            k: v for k, v in det.items() if k not in ("scene_id", "image_id", "category_id", "bbox", "score", "time")
        }
        entry["obj_id"] = integer(get_key(det, "category_id", path, where), path, f"{where}.category_id")
        entry["bbox"] = numbers(get_key(det, "bbox", path, where), 4, path, f"{where}.bbox")
        entry["score"] = number(get_key(det, "score", path, where), path, f"{where}.score")
        entry["time"] = number(det.get("time", -1.0), path, f"{where}.time")
        out.setdefault((scene_id, im_id), []).append(entry)
    return {key: sorted(dets, key=lambda d: -d["score"]) for key, dets in sorted(out.items())}


def save_bop_detections(path: PathLike, detections: Iterable[Mapping[str, Any]]) -> None:
    """Write detections (BOP keys: ``scene_id, image_id, category_id, bbox, score, time``) as a BOP JSON list.

    Args:
        path: output file (parent folders created).
        detections: entries with the BOP keys; ``bbox`` any array-like of 4 numbers.
    """
    rows = []
    for i, det in enumerate(detections):
        where = f"detection {i}"
        row = dict(det)
        for key in ("scene_id", "image_id", "category_id"):
            row[key] = int(get_key(det, key, path, where))
        row["bbox"] = numbers(to_list(get_key(det, "bbox", path, where)), 4, path, f"{where}.bbox").tolist()
        row["score"] = float(get_key(det, "score", path, where))
        row["time"] = float(det.get("time", -1.0))
        rows.append(row)
    write_json(path, rows)


def best_detection(
    detections: Mapping[tuple[int, int], list[Mapping[str, Any]]], scene_id: int, im_id: int, obj_id: int
) -> np.ndarray | None:
    """The highest-scoring box of ``obj_id`` in image ``(scene_id, im_id)`` (``(4,)`` xywh), None when there is none.

    Example:
        >>> best_detection({(1, 0): [{"obj_id": 2, "bbox": np.ones(4), "score": 0.3}]}, 1, 0, 2).tolist()
        [1.0, 1.0, 1.0, 1.0]
    """
    cands = [d for d in detections.get((int(scene_id), int(im_id)), []) if int(d["obj_id"]) == int(obj_id)]
    if not cands:
        return None
    return np.asarray(max(cands, key=lambda d: float(d["score"]))["bbox"], dtype=np.float64)
