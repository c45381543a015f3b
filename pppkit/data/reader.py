"""Disk reader of the PPP-Net layout: stored frames, detections and object metadata of a dataset folder."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pppkit._errors import MissingFileError
from pppkit.io._json import read_json
from pppkit.sim import OBJECT_MATERIALS, PRIOR_INTERFACES, Material, ObjectModel, object_from_mesh

from .layout import (
    ANGLE_SUFFIXES,
    MASK_VISIB_DIR,
    NOCS_DIR,
    NORMALS_DIR,
    POL_DIR,
    decode_nocs,
    decode_normals,
    read_image,
)
from .samples import ObjectMeta

__all__ = ["decode_frame", "load_object_meta", "load_pred_boxes", "read_frame"]


def load_pred_boxes(folder: Path) -> dict[int, np.ndarray]:
    """Detections of ``folder/pred_bbox.json``: image id -> ``(4,)`` xywh box (the best-scoring one of a list)."""
    path = folder / "pred_bbox.json"
    if not path.is_file():
        raise MissingFileError(f"{path}: pred_bbox.json not found (bbox='pred')")
    data = read_json(path)
    out = {}
    for key, value in data.items():
        if isinstance(value, list) and value and isinstance(value[0], (dict, list)):
            cands = [v if isinstance(v, dict) else {"bbox": v, "score": 1.0} for v in value]
            value = max(cands, key=lambda v: float(v.get("score", 1.0)))
        box = value["bbox"] if isinstance(value, dict) else value
        try:
            arr = np.asarray(box, dtype=np.float64).reshape(4)
        except (ValueError, TypeError) as err:
            raise ValueError(f"{path}: image {key}: box must be 4 numbers [x, y, w, h], got {box!r}") from err
        out[int(key)] = arr
    return out


def load_object_meta(
    obj_id: int,
    name: str,
    info: dict[str, Any],
    models_root: Path,
    num_points: int,
    etas: Mapping[str, float] | None,
    sym_max_step: float,
) -> ObjectMeta:
    """An object's :class:`ObjectMeta` from its ``models_info`` entry and mesh ``models_root/obj_{id:06d}.*``.

    The refractive index comes from ``etas`` (by name), else ``info["eta"]``, else the zoo's; the
    priors' interface count from ``info["interfaces"]``, else the zoo's, else 1.
    """
    mesh_path = next(
        (
            models_root / f"obj_{obj_id:06d}{ext}"
            for ext in (".ply", ".obj", ".stl")
            if (models_root / f"obj_{obj_id:06d}{ext}").is_file()
        ),
        None,
    )
    if mesh_path is None:
        raise MissingFileError(f"{models_root}/obj_{obj_id:06d}.ply: model mesh not found")
    name = str(info.get("name", name))
    if etas is not None and name in etas:
        eta = float(etas[name])
    elif "eta" in info:
        eta = float(info["eta"])
    elif name in OBJECT_MATERIALS:
        eta = OBJECT_MATERIALS[name].eta
    else:
        raise ValueError(f"{models_root / 'models_info.json'}: object {obj_id} ({name!r}) has no 'eta'; pass etas=")
    obj = object_from_mesh(
        mesh_path,
        name,
        Material("diffuse", eta=max(eta, 1.0001)),
        unit="mm",
        obj_id=obj_id,
        num_points=num_points,
        seed=0,
    )
    # the stored models_info keeps the authors' model frame (and its symmetries); points come from the mesh
    extents = info.get("extents", obj.extents)
    return ObjectMeta(
        obj_id,
        name,
        eta,
        obj.points + _frame_offset(info, obj),
        extents,
        info["diameter"],
        info,
        sym_max_step,
        int(info.get("interfaces", PRIOR_INTERFACES.get(name, 1))),
    )


def read_frame(folder: Path, im_id: int, instance: int) -> dict[str, np.ndarray]:
    """Frame ``im_id`` of an object folder as stored: quad ``(4, H, W, C)`` and mask ``(H, W)`` (uint8 / uint16), encoded normals / nocs ``(H, W, 3)``.

    ``instance`` picks the BOP per-instance mask files ``{im_id}_{instance}.png`` where they exist.
    """
    imgs = [read_image(folder / POL_DIR / f"{im_id:06d}_{s}.png") for s in ANGLE_SUFFIXES]
    shapes = {im.shape for im in imgs}
    if len(shapes) != 1:
        raise ValueError(f"{folder / POL_DIR}: images of frame {im_id} differ in size: {sorted(shapes)}")
    quad = np.stack([im if im.ndim == 3 else im[..., None] for im in imgs])
    # one object per image in the PPP-Net layout ({im_id}.png); BOP names per-object files {im_id}_{k}.png
    name = f"{im_id:06d}_{instance:06d}.png"
    if not (folder / MASK_VISIB_DIR / name).is_file():
        name = f"{im_id:06d}.png"
    mask_path = folder / MASK_VISIB_DIR / name
    mask = read_image(mask_path)
    if mask.ndim == 3:
        mask = mask[..., 0]
    if mask.shape != quad.shape[1:3]:
        raise ValueError(f"{mask_path}: size {mask.shape} differs from the polarised images {quad.shape[1:3]}")
    raw = {"quad": quad, "mask": mask}
    for key, what in (("normals", NORMALS_DIR), ("nocs", NOCS_DIR)):
        raw[key] = read_image(folder / what / name)
        if raw[key].shape[:2] != mask.shape:
            raise ValueError(f"{folder / what / name}: size {raw[key].shape[:2]} differs from the mask {mask.shape}")
    return raw


def decode_frame(raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Arrays of :func:`read_frame` (or a window of them) -> quad ``(4, C, h, w)`` float32 in [0, 1], mask_visib, normals, nocs."""
    scale = 65535.0 if raw["quad"].dtype == np.uint16 else 255.0
    quad = raw["quad"].astype(np.float32) / scale
    return {
        "quad": quad.transpose(0, 3, 1, 2),
        "mask_visib": raw["mask"] > 0,
        "normals": decode_normals(raw["normals"]),
        "nocs": decode_nocs(raw["nocs"]),
    }


def _frame_offset(info: Mapping[str, Any], obj: ObjectModel) -> np.ndarray:
    """Translation from the re-centred mesh frame back to the frame of ``models_info`` (0 for pppkit data)."""
    if all(f"min_{a}" in info for a in "xyz") and all(f"size_{a}" in info for a in "xyz"):
        center = np.array(
            [info[f"min_{a}"] + 0.5 * info[f"size_{a}"] for a in "xyz"],
            dtype=np.float32,
        )
        return center
    return np.zeros(3, np.float32)
