"""``models_info.json`` (BOP): millimetres on disk, metres in memory."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ._json import PathLike, get_key, int_keyed, number, numbers, read_json, to_list, write_json

__all__ = ["load_models_info", "save_models_info"]

_LENGTH_KEYS = ("diameter", "min_x", "min_y", "min_z", "size_x", "size_y", "size_z")
_TRANSLATION_INDICES = (3, 7, 11)  # translation entries of a row-major 4x4


def _discrete(syms: Any, scale: float, path: PathLike, where: str) -> list[list[float]]:
    if not isinstance(syms, list):
        raise ValueError(f"{path}: {where} must be a list of 4x4 matrices, got {type(syms).__name__}")
    out = []
    for i, sym in enumerate(syms):
        mat = numbers(sym, 16, path, f"{where}[{i}]")
        mat[list(_TRANSLATION_INDICES)] *= scale
        out.append(mat.tolist())
    return out


def _continuous(syms: Any, scale: float, path: PathLike, where: str) -> list[dict[str, list[float]]]:
    if not isinstance(syms, list):
        raise ValueError(f"{path}: {where} must be a list of {{axis, offset}} objects, got {type(syms).__name__}")
    out = []
    for i, sym in enumerate(syms):
        axis = numbers(get_key(sym, "axis", path, f"{where}[{i}]"), 3, path, f"{where}[{i}].axis")
        offset = numbers(get_key(sym, "offset", path, f"{where}[{i}]"), 3, path, f"{where}[{i}].offset")
        out.append({"axis": axis.tolist(), "offset": (offset * scale).tolist()})
    return out


def load_models_info(path: PathLike) -> dict[int, dict[str, Any]]:
    """Read a BOP ``models_info.json`` and convert lengths from millimetres to metres.

    Every entry keeps the BOP keys (``diameter``, ``min_x/y/z``, ``size_x/y/z`` in metres,
    ``symmetries_discrete`` with the 4x4 translation entries in metres, ``symmetries_continuous``
    with ``offset`` in metres) and gains ``extents`` (3,) ``= (size_x, size_y, size_z)`` and
    ``unit = "m"`` (read by :func:`pppkit.geometry.symmetry_transforms`). Unknown keys are kept.

    Args:
        path: the JSON file.

    Returns:
        ``{obj_id: entry}`` sorted by ``obj_id``.

    Raises:
        ValueError: corrupt JSON, a non-integer object id, or a missing/non-numeric key
            (the message names the file, object and key).

    Example:
        >>> import json, tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "models_info.json")
        >>> info = {"diameter": 100.0, "min_x": -25, "min_y": -25, "min_z": -40, "size_x": 50, "size_y": 50, "size_z": 80}
        >>> _ = open(p, "w").write(json.dumps({"1": info}))
        >>> e = load_models_info(p)[1]
        >>> e["diameter"], e["extents"].tolist()
        (0.1, [0.05, 0.05, 0.08])
    """
    infos = int_keyed(read_json(path), path, "object id")
    out = {}
    for obj_id, entry in infos.items():
        where = f"object {obj_id}"
        if not isinstance(entry, Mapping):
            raise ValueError(f"{path}: {where} must be a JSON object, got {type(entry).__name__}")
        new = dict(entry)
        for key in _LENGTH_KEYS:
            new[key] = number(get_key(entry, key, path, where), path, f"{where}.{key}") * 1e-3
        if "symmetries_discrete" in entry:
            new["symmetries_discrete"] = _discrete(
                entry["symmetries_discrete"], 1e-3, path, f"{where}.symmetries_discrete"
            )
        if "symmetries_continuous" in entry:
            new["symmetries_continuous"] = _continuous(
                entry["symmetries_continuous"], 1e-3, path, f"{where}.symmetries_continuous"
            )
        new["extents"] = np.array([new["size_x"], new["size_y"], new["size_z"]])
        new["unit"] = "m"
        out[obj_id] = new
    return out


def save_models_info(path: PathLike, infos: Mapping[int, Mapping[str, Any]]) -> None:
    """Write entries in metres (as returned by :func:`load_models_info`) as a BOP file in millimetres.

    ``size_*`` default to ``extents`` and ``min_*`` to ``-size / 2`` (a box-centred model frame,
    pppkit's NOCS convention) when absent; ``extents`` and ``unit`` are not written; other keys
    are written unchanged.

    Args:
        path: output JSON file (parent folders are created).
        infos: ``{obj_id: entry}`` in metres (``diameter`` required).

    Example:
        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "models_info.json")
        >>> save_models_info(p, {3: {"diameter": 0.2, "extents": [0.1, 0.1, 0.15]}})
        >>> e = load_models_info(p)[3]
        >>> round(e["min_z"], 6), round(e["size_z"], 6)
        (-0.075, 0.15)
    """
    data = {}
    for obj_id, entry in infos.items():
        where = f"object {obj_id}"
        if entry.get("unit", "m") != "m":
            raise ValueError(f"{path}: {where} has unit {entry.get('unit')!r}; save_models_info expects metres")
        out = {k: v for k, v in entry.items() if k not in ("extents", "unit")}
        out["diameter"] = number(get_key(entry, "diameter", path, where), path, f"{where}.diameter") * 1e3
        if all(f"size_{a}" in entry for a in "xyz"):
            size = numbers([entry[f"size_{a}"] for a in "xyz"], 3, path, f"{where}.size_*")
        else:
            size = numbers(get_key(entry, "extents", path, where), 3, path, f"{where}.extents")
        if all(f"min_{a}" in entry for a in "xyz"):
            low = numbers([entry[f"min_{a}"] for a in "xyz"], 3, path, f"{where}.min_*")
        else:
            low = -size / 2
        for i, a in enumerate("xyz"):
            out[f"min_{a}"] = float(low[i]) * 1e3
            out[f"size_{a}"] = float(size[i]) * 1e3
        if "symmetries_discrete" in entry:
            syms = [to_list(s) for s in entry["symmetries_discrete"]]
            out["symmetries_discrete"] = _discrete(syms, 1e3, path, f"{where}.symmetries_discrete")
        if "symmetries_continuous" in entry:
            syms = [
                {k: to_list(get_key(s, k, path, f"{where}.symmetries_continuous[{i}]")) for k in ("axis", "offset")}
                for i, s in enumerate(entry["symmetries_continuous"])
            ]
            out["symmetries_continuous"] = _continuous(syms, 1e3, path, f"{where}.symmetries_continuous")
        data[str(int(obj_id))] = out
    write_json(path, data)
