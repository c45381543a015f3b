"""Per-scene BOP files: ``scene_gt.json``, ``scene_camera.json``, ``scene_gt_info.json``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ._json import PathLike, get_key, int_keyed, integer, number, numbers, read_json, to_list, unit_scale, write_json

__all__ = [
    "load_scene_camera",
    "load_scene_gt",
    "load_scene_gt_info",
    "save_scene_camera",
    "save_scene_gt",
    "save_scene_gt_info",
]


def _entries(value: Any, path: PathLike, where: str) -> list[Any]:
    if not isinstance(value, list):
        raise ValueError(f"{path}: {where} must be a list of per-object entries, got {type(value).__name__}")
    return value


def load_scene_gt(path: PathLike, unit: str = "m") -> dict[int, list[dict[str, Any]]]:
    """Read ``scene_gt.json``: ``cam_R_m2c`` (row-major 3x3), ``cam_t_m2c`` and ``obj_id`` per object.

    Args:
        path: the JSON file.
        unit: unit of ``cam_t_m2c`` on disk: ``"m"`` (the authors' PPP-Net layout) or ``"mm"`` (BOP).

    Returns:
        ``{im_id: [{"obj_id": int, "R": (3, 3) ndarray, "t": (3,) ndarray metres}, ...]}``.

    Raises:
        ValueError: corrupt JSON or a missing/malformed key (named with file, image and index).

    Example:
        >>> import tempfile, os
        >>> import numpy as np
        >>> p = os.path.join(tempfile.mkdtemp(), "scene_gt.json")
        >>> save_scene_gt(p, {0: [{"obj_id": 2, "R": np.eye(3), "t": np.array([0.0, 0.0, 0.5])}]}, unit="mm")
        >>> load_scene_gt(p, unit="mm")[0][0]["t"].tolist()
        [0.0, 0.0, 0.5]
    """
    scale = unit_scale(unit)
    out = {}
    for im_id, objs in int_keyed(read_json(path), path, "image id").items():
        rows = []
        for i, obj in enumerate(_entries(objs, path, f"image {im_id}")):
            where = f"image {im_id}[{i}]"
            R = numbers(get_key(obj, "cam_R_m2c", path, where), 9, path, f"{where}.cam_R_m2c").reshape(3, 3)
            t = numbers(get_key(obj, "cam_t_m2c", path, where), 3, path, f"{where}.cam_t_m2c") * scale
            obj_id = integer(get_key(obj, "obj_id", path, where), path, f"{where}.obj_id")
            rows.append({"obj_id": obj_id, "R": R, "t": t})
        out[im_id] = rows
    return out


def save_scene_gt(path: PathLike, gt: Mapping[int, Sequence[Mapping[str, Any]]], unit: str = "m") -> None:
    """Write ``scene_gt.json`` from ``{im_id: [{"obj_id", "R" (3, 3), "t" (3,) metres}]}``.

    Args:
        path: output file (parent folders are created).
        gt: poses in metres (numpy, torch or lists).
        unit: unit written for ``cam_t_m2c``: ``"m"`` (PPP-Net layout) or ``"mm"`` (BOP).
    """
    scale = unit_scale(unit)
    data = {}
    for im_id, objs in gt.items():
        data[str(int(im_id))] = [
            {
                "cam_R_m2c": numbers(
                    to_list(get_key(o, "R", path, f"image {im_id}[{i}]")), 9, path, f"image {im_id}[{i}].R"
                ).tolist(),
                "cam_t_m2c": (
                    numbers(to_list(get_key(o, "t", path, f"image {im_id}[{i}]")), 3, path, f"image {im_id}[{i}].t")
                    / scale
                ).tolist(),
                "obj_id": int(get_key(o, "obj_id", path, f"image {im_id}[{i}]")),
            }
            for i, o in enumerate(objs)
        ]
    write_json(path, data)


def load_scene_camera(path: PathLike, unit: str = "mm") -> dict[int, dict[str, Any]]:
    """Read ``scene_camera.json``: ``cam_K`` (row-major 3x3), ``depth_scale`` and optional extrinsics.

    Args:
        path: the JSON file.
        unit: unit of ``cam_t_w2c`` on disk (BOP: ``"mm"``).

    Returns:
        ``{im_id: {"K": (3, 3), "depth_scale": float (1.0 when absent), and when present
        "R_w2c": (3, 3), "t_w2c": (3,) metres; other keys unchanged}}``.

    Example:
        >>> import tempfile, os
        >>> import numpy as np
        >>> p = os.path.join(tempfile.mkdtemp(), "scene_camera.json")
        >>> K = np.array([[351.45, 0, 303.65], [0, 351.48, 251.42], [0, 0, 1]])
        >>> save_scene_camera(p, {5: {"K": K, "depth_scale": 0.1}})
        >>> cam = load_scene_camera(p)[5]
        >>> float(cam["K"][0, 2]), cam["depth_scale"]
        (303.65, 0.1)
    """
    scale = unit_scale(unit)
    out = {}
    for im_id, cam in int_keyed(read_json(path), path, "image id").items():
        where = f"image {im_id}"
        entry = (
            {k: v for k, v in cam.items() if k not in ("cam_K", "cam_R_w2c", "cam_t_w2c")}
            if isinstance(cam, Mapping)
            else {}
        )
        entry["K"] = numbers(get_key(cam, "cam_K", path, where), 9, path, f"{where}.cam_K").reshape(3, 3)
        entry["depth_scale"] = number(cam.get("depth_scale", 1.0), path, f"{where}.depth_scale")
        if "cam_R_w2c" in cam:
            entry["R_w2c"] = numbers(cam["cam_R_w2c"], 9, path, f"{where}.cam_R_w2c").reshape(3, 3)
        if "cam_t_w2c" in cam:
            entry["t_w2c"] = numbers(cam["cam_t_w2c"], 3, path, f"{where}.cam_t_w2c") * scale
        out[im_id] = entry
    return out


def save_scene_camera(path: PathLike, cameras: Mapping[int, Mapping[str, Any]], unit: str = "mm") -> None:
    """Write ``scene_camera.json`` from ``{im_id: {"K", "depth_scale"?, "R_w2c"?, "t_w2c"? (metres), ...}}``.

    Args:
        path: output file.
        cameras: per-image cameras as returned by :func:`load_scene_camera`.
        unit: unit written for ``cam_t_w2c`` (BOP: ``"mm"``).
    """
    scale = unit_scale(unit)
    data = {}
    for im_id, cam in cameras.items():
        where = f"image {im_id}"
        entry = {k: v for k, v in cam.items() if k not in ("K", "R_w2c", "t_w2c")}
        entry["cam_K"] = numbers(to_list(get_key(cam, "K", path, where)), 9, path, f"{where}.K").tolist()
        entry["depth_scale"] = float(cam.get("depth_scale", 1.0))
        if "R_w2c" in cam:
            entry["cam_R_w2c"] = numbers(to_list(cam["R_w2c"]), 9, path, f"{where}.R_w2c").tolist()
        if "t_w2c" in cam:
            entry["cam_t_w2c"] = (numbers(to_list(cam["t_w2c"]), 3, path, f"{where}.t_w2c") / scale).tolist()
        data[str(int(im_id))] = entry
    write_json(path, data)


_BOX_KEYS = ("bbox_obj", "bbox_visib")


def load_scene_gt_info(path: PathLike) -> dict[int, list[dict[str, Any]]]:
    """Read ``scene_gt_info.json``: per object ``bbox_obj``, ``bbox_visib`` (x, y, w, h px), counts, ``visib_fract``.

    Boxes become (4,) float arrays; ``px_count_*`` and ``visib_fract`` stay numbers; other keys are
    kept. An entry needs at least one of the two boxes.

    Returns:
        ``{im_id: [entry, ...]}`` in the order of ``scene_gt.json``.

    Example:
        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "scene_gt_info.json")
        >>> save_scene_gt_info(p, {0: [{"bbox_obj": [10, 20, 30, 40], "bbox_visib": [10, 20, 30, 35], "visib_fract": 0.9}]})
        >>> load_scene_gt_info(p)[0][0]["bbox_visib"].tolist()
        [10.0, 20.0, 30.0, 35.0]
    """
    out = {}
    for im_id, objs in int_keyed(read_json(path), path, "image id").items():
        rows = []
        for i, obj in enumerate(_entries(objs, path, f"image {im_id}")):
            where = f"image {im_id}[{i}]"
            if not isinstance(obj, Mapping):
                raise ValueError(f"{path}: {where} must be a JSON object, got {type(obj).__name__}")
            if not any(k in obj for k in _BOX_KEYS):
                raise ValueError(f"{path}: {where} is missing key 'bbox_obj' (and 'bbox_visib')")
            entry = dict(obj)
            for key in _BOX_KEYS:
                if key in obj:
                    entry[key] = numbers(obj[key], 4, path, f"{where}.{key}")
            for key, value in obj.items():
                if key.startswith("px_count") or key == "visib_fract":
                    entry[key] = number(value, path, f"{where}.{key}")
            rows.append(entry)
        out[im_id] = rows
    return out


def save_scene_gt_info(path: PathLike, infos: Mapping[int, Sequence[Mapping[str, Any]]]) -> None:
    """Write ``scene_gt_info.json`` from ``{im_id: [entry, ...]}`` (boxes as arrays or lists, xywh px)."""
    data = {}
    for im_id, objs in infos.items():
        rows = []
        for o in objs:
            entry = dict(o)
            for key in _BOX_KEYS:
                if key in o:
                    # BOP writes integer boxes; keep sub-pixel boxes as floats.
                    entry[key] = [int(v) if v.is_integer() else v for v in to_list(o[key])]
            for key, value in o.items():
                if key.startswith("px_count"):
                    entry[key] = int(value)
                elif key == "visib_fract":
                    entry[key] = float(value)
            rows.append(entry)
        data[str(int(im_id))] = rows
    write_json(path, data)
