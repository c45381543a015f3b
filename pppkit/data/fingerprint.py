"""Dataset fingerprints: what rendered a simulated dataset, stored beside it and checked before reuse.

A fingerprint is a readable dict of everything that determines a rendered dataset's bytes and
splits: the renderer version, the camera, the scene/sensor config, the seed, the split fractions,
whether depth is written, and per object its id, mesh (a SHA-256 of the vertices and faces) and
material. :func:`write_dataset <pppkit.data.write_dataset>` stores it in ``root/fingerprint.json``
as ``{"hash": ..., "fingerprint": {...}}`` and refuses to add frames to a dataset rendered with
other settings (:class:`DatasetMismatchError` names the keys that differ). The number of frames is
not part of it: rendering more frames with the same settings only adds frames.

Across machines: a fingerprint holds settings, not rendered pixels, so a dataset rendered on one
CPU is accepted on another (its frames may differ there in the last bits, docs/simulator.md,
Reproducibility). Numbers compare within :data:`FLOAT_RTOL`, and the mesh hash rounds vertices to
the nanometre; the stored ``hash`` is a label for reports, never compared.

Objects are compared one by one: a root may hold several objects rendered by separate calls
(each call's objects must match what the root holds for them; new objects are added).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import numpy as np

from pppkit._errors import UserError
from pppkit.sim import RENDERER_VERSION, Camera, ObjectModel, SceneConfig

__all__ = [
    "FINGERPRINT_FILE",
    "FLOAT_RTOL",
    "DatasetMismatchError",
    "fingerprint_diff",
    "fingerprint_hash",
    "load_fingerprint",
    "render_fingerprint",
    "select_objects",
]

#: Name of the fingerprint file in a rendered dataset's root.
FINGERPRINT_FILE = "fingerprint.json"
#: Relative tolerance of numbers in :func:`fingerprint_diff`: a float that differs only in its last
#: bits (computed on another CPU) is the same setting.
FLOAT_RTOL = 1e-9


class DatasetMismatchError(UserError):
    """A dataset on disk was rendered with other settings than the ones asked for (or with unknown ones)."""


def _json_roundtrip(value: Any) -> Any:
    """Tuples -> lists, keys -> strings: the form a fingerprint has after it was stored and read back."""
    return json.loads(json.dumps(value))


def _mesh_sha256(obj: ObjectModel) -> str:
    """SHA-256 of the model-frame mesh: vertices rounded to the nanometre (float noise across platforms), faces."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(np.round(np.asarray(obj.mesh.vertices, np.float64), 9)).tobytes())
    h.update(np.ascontiguousarray(np.asarray(obj.mesh.faces, np.int64)).tobytes())
    return h.hexdigest()


def _object_entry(obj: ObjectModel) -> dict[str, Any]:
    m = obj.material
    material = {f.name: getattr(m, f.name) for f in fields(m)}
    ior = m.render_ior
    material["ior"] = [ior.real, ior.imag]
    return {"obj_id": int(obj.obj_id), "mesh_sha256": _mesh_sha256(obj), "material": material}


def _scene_entry(config: SceneConfig) -> dict[str, Any]:
    """The scene config as stored; without companions the key is left out, so renders made before it existed still match."""
    scene = asdict(config)
    if not scene["companions"]:
        del scene["companions"]
    return scene


def render_fingerprint(
    objects: Sequence[ObjectModel],
    camera: Camera,
    config: SceneConfig,
    seed: int,
    train_fraction: float,
    val_fraction: float,
    write_depth: bool,
) -> dict[str, Any]:
    """The fingerprint of a render: a plain, JSON-ready dict (see the module docstring).

    Args:
        objects: the rendered objects.
        camera: the camera; config: the scene and sensor config.
        seed: the render seed; train_fraction / val_fraction: the split fractions of
            :func:`~pppkit.data.splits.make_split` (the share of frames for training, then of those for validation).
        write_depth: whether ``depth/`` is written.

    Returns:
        ``{"renderer", "camera", "scene", "seed", "split", "write_depth", "objects": {name: {"obj_id",
        "mesh_sha256", "material"}}}``.

    Example:
        >>> from pppkit.sim import DEFAULT_CAMERA, get_object
        >>> fp = render_fingerprint([get_object("can")], DEFAULT_CAMERA, SceneConfig(), 0, 0.1, 0.1, True)
        >>> sorted(fp), fp["camera"]["width"], fp["objects"]["can"]["material"]["kind"]
        (['camera', 'objects', 'renderer', 'scene', 'seed', 'split', 'write_depth'], 612, 'metal')
    """
    return _json_roundtrip(
        {
            "renderer": RENDERER_VERSION,
            "camera": asdict(camera),
            "scene": _scene_entry(config),
            "seed": int(seed),
            "split": {"train_fraction": float(train_fraction), "val_fraction": float(val_fraction)},
            "write_depth": bool(write_depth),
            "objects": {obj.name: _object_entry(obj) for obj in objects},
        }
    )


def fingerprint_hash(fingerprint: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of the canonical JSON of a fingerprint (sorted keys).

    Example:
        >>> fingerprint_hash({"a": 1, "b": [1, 2]}) == fingerprint_hash({"b": (1, 2), "a": 1})
        True
    """
    text = json.dumps(_json_roundtrip(fingerprint), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def select_objects(fingerprint: Mapping[str, Any], names: Sequence[str]) -> dict[str, Any]:
    """The fingerprint restricted to the objects ``names`` (those it has), e.g. to compare two datasets on shared objects.

    Example:
        >>> select_objects({"seed": 0, "objects": {"cup": {}, "can": {}}}, ["can", "fork"])
        {'seed': 0, 'objects': {'can': {}}}
    """
    objects = fingerprint.get("objects", {})
    return {**fingerprint, "objects": {n: objects[n] for n in names if n in objects}}


def fingerprint_diff(stored: Mapping[str, Any], wanted: Mapping[str, Any], *, objects: str = "shared") -> list[str]:
    """Dotted keys whose values differ between two fingerprints (sorted).

    Args:
        stored / wanted: fingerprints (or any nested mappings).
        objects: ``"shared"`` compares only the objects both have (a dataset may gain objects);
            ``"all"`` also reports an object that only one of them has.

    Example:
        >>> a = {"camera": {"width": 612, "fx": 351.45}, "seed": 0, "objects": {"cup": {"obj_id": 1}}}
        >>> b = {"camera": {"width": 306, "fx": 175.7}, "seed": 0, "objects": {"cup": {"obj_id": 1}, "can": {"obj_id": 3}}}
        >>> fingerprint_diff(a, b), fingerprint_diff(a, b, objects="all")
        (['camera.fx', 'camera.width'], ['camera.fx', 'camera.width', 'objects.can'])
    """
    if objects not in ("shared", "all"):
        raise ValueError(f"objects must be 'shared' or 'all', got {objects!r}")
    a, b = dict(_json_roundtrip(stored)), dict(_json_roundtrip(wanted))
    if objects == "shared":
        shared = set(a.get("objects", {})) & set(b.get("objects", {}))
        a = select_objects(a, sorted(shared)) if "objects" in a else a
        b = select_objects(b, sorted(shared)) if "objects" in b else b
    return sorted(_diff(a, b, ""))


def _diff(a: Any, b: Any, prefix: str) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in set(a) | set(b):
            name = f"{prefix}{key}"
            if key not in a or key not in b:
                out.append(name)
            else:
                out.extend(_diff(a[key], b[key], name + "."))
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        name = prefix.rstrip(".")
        return [name] if any(_diff(x, y, name) for x, y in zip(a, b, strict=True)) else []
    if _is_number(a) and _is_number(b):
        # numbers computed on another CPU may differ in the last bits: that is not another setting
        return [] if math.isclose(a, b, rel_tol=FLOAT_RTOL, abs_tol=1e-12) else [prefix.rstrip(".")]
    return [] if a == b else [prefix.rstrip(".")]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def load_fingerprint(root: str | Path) -> dict[str, Any] | None:
    """The fingerprint stored in ``root/fingerprint.json``, or None when there is none (older or real data).

    Raises:
        DatasetMismatchError: the file exists but is not a fingerprint file (names it).
    """
    path = Path(root) / FINGERPRINT_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise DatasetMismatchError(f"{path}: not a fingerprint file ({err})") from err
    if not isinstance(data, dict) or not isinstance(data.get("fingerprint"), dict):
        raise DatasetMismatchError(f"{path}: not a fingerprint file (needs a 'fingerprint' mapping)")
    return data["fingerprint"]
