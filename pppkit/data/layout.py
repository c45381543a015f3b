"""On-disk dataset layout (the authors' PPP-Net layout + BOP extras): writer, frame reader, encodings.

```
root/
  models/models_info.json            BOP form (mm), + "name", "eta", "material" per object
  models/obj_{obj_id:06d}.ply        meshes in mm (BOP convention)
  fingerprint.json                   what rendered it (pppkit.data.fingerprint): checked before reuse
  split.json                         {"train": {name: [im_id, ...]}, "val": {...}, "test": {...}, ...}
  <name>/                            one folder per object (scene_id = obj_id)
    pol/{im_id:06d}_{0,45,90,135}.png    RGB, 8 or 16 bit, linear radiance
    mask/{im_id:06d}.png                 full mask (8 bit, 0/255)
    mask_visib/{im_id:06d}.png           visible mask (8 bit, 0/255)
    gt_normals_visib/{im_id:06d}.png     16-bit RGB, (n + 1) / 2 * 65535, 0 outside the mask
    gt_nocs_visib/{im_id:06d}.png        16-bit RGB, nocs * 65535, 0 outside the mask
    depth/{im_id:06d}.png                16-bit depth, mm = value * depth_scale (BOP)
    scene_gt.json (metres), scene_gt_info.json, scene_camera.json
    .frames/{im_id:06d}.json             per-frame record; written last = the frame is complete
```

Every file of a frame is written to a temporary name and renamed (atomic), the record last, so
an interrupted run (even a killed one) leaves no half-written frame and a re-run renders only what
is missing: it writes a killed frame's temporary names again and renames them, so the result is
byte-identical to an uninterrupted render.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm.auto import tqdm

from pppkit.io import (
    load_models_info,
    save_models_info,
    save_scene_camera,
    save_scene_gt,
    save_scene_gt_info,
)

from pppkit.sim import Camera, Frame, ObjectModel, SceneConfig, render_frame, resolve_objects

from .fingerprint import (
    FINGERPRINT_FILE,
    DatasetMismatchError,
    fingerprint_diff,
    fingerprint_hash,
    load_fingerprint,
    render_fingerprint,
)
from .sampling import seed_from

__all__ = [
    "ANGLE_SUFFIXES",
    "DEPTH_SCALE",
    "decode_nocs",
    "decode_normals",
    "encode_nocs",
    "encode_normals",
    "frame_uniform",
    "load_split",
    "make_split",
    "read_image",
    "split_validation",
    "with_validation",
    "write_dataset",
    "write_frame",
]

ANGLE_SUFFIXES = ("0", "45", "90", "135")
DEPTH_SCALE = 0.1  # mm per depth unit (BOP convention: depth_mm = value * depth_scale)
# PNG settings, measured on 612x512 frames with OpenCV 5: its default (zlib level 1, RLE
# strategy) is the fastest and smallest for masks, normals, NOCS and depth; the noisy polarised
# images gain nothing from matching, and Huffman-only coding writes them ~12 % faster at the same
# size. (Setting IMWRITE_PNG_COMPRESSION would switch to zlib's default strategy: 2-4x slower.)
_PNG_NOISY = (cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY)


def read_image(path: str | Path) -> np.ndarray:
    """Read a PNG unchanged (8 or 16 bit); colour images come back RGB ``(H, W, 3)``.

    Raises:
        FileNotFoundError: the file does not exist (message names it).
        ValueError: the file cannot be decoded (corrupt / not an image).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: cannot decode image (corrupt or not a PNG)")
    if img.ndim == 3:
        img = img[..., 2::-1] if img.shape[2] >= 3 else img
    return np.ascontiguousarray(img)


def _write_png(path: Path, img: np.ndarray, params: Sequence[int] = ()) -> None:
    """Write atomically (temp file + rename); ``img`` gray ``(H, W)`` or ``(H, W, 3)`` in OpenCV's BGR order."""
    tmp = path.with_name(f".{path.name}.tmp.png")
    if not cv2.imwrite(str(tmp), img, list(params)):
        raise OSError(f"{path}: cannot write image")
    os.replace(tmp, path)


def _write_json_atomic(path: Path, data: Any, indent: int | None = None) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=indent))
    os.replace(tmp, path)


def _quantise_hwc(
    chw: np.ndarray,
    scale: float,
    offset: float,
    maxval: int,
    dtype: type,
    *,
    bgr: bool,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """``round(clip(x * scale + offset, 0, maxval))`` of ``(3, H, W)`` as contiguous ``(H, W, 3)`` integers.

    Quantised channel-first (contiguous, vectorised) and interleaved by ``cv2.merge``, ~2x faster
    than a strided transpose. ``bgr`` reverses the channels (OpenCV's order); rounding is half up;
    ``mask`` ``(H, W)`` zeroes the pixels outside it.
    """
    q = chw * np.float32(scale)
    q += np.float32(offset + 0.5)
    np.clip(q, 0.0, np.float32(maxval + 0.499), out=q)  # the truncation below rounds
    enc = q.astype(dtype)
    if mask is not None:
        enc *= mask
    return cv2.merge(list(enc[::-1] if bgr else enc))


def encode_normals(normals: np.ndarray, mask: np.ndarray, *, bgr: bool = False) -> np.ndarray:
    """Unit normals ``(3, H, W)`` -> uint16 RGB ``(H, W, 3)`` as ``(n + 1) / 2 * 65535``; 0 outside ``mask``.

    ``bgr`` gives the channels in OpenCV's order (to write with ``cv2.imwrite``).

    Example:
        >>> n = np.zeros((3, 1, 2), np.float32); n[2] = -1.0
        >>> encode_normals(n, np.array([[True, False]]))[0].tolist()
        [[32768, 32768, 0], [0, 0, 0]]
    """
    # the clip to [0, 65535] is the clip of n to [-1, 1]
    return _quantise_hwc(normals, 32767.5, 32767.5, 65535, np.uint16, bgr=bgr, mask=mask)


def decode_normals(img: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_normals` (8- or 16-bit) -> float32 ``(3, H, W)``, renormalised; 0 where the pixel is 0."""
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    # channel-first and channel by channel: the same values as a norm over the last axis, ~5x faster
    chw = np.ascontiguousarray(img.transpose(2, 0, 1))
    n = chw.astype(np.float32) / scale * 2.0 - 1.0
    norm = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    valid = (chw[0] | chw[1] | chw[2]) > 0
    return np.where(valid, n / np.maximum(norm, 1e-12), 0.0).astype(np.float32)


def encode_nocs(nocs: np.ndarray, mask: np.ndarray, *, bgr: bool = False) -> np.ndarray:
    """NOCS ``(3, H, W)`` in [0, 1] -> uint16 RGB ``(H, W, 3)``; 0 outside ``mask`` (``bgr``: OpenCV's order)."""
    return _quantise_hwc(nocs, 65535.0, 0.0, 65535, np.uint16, bgr=bgr, mask=mask)


def decode_nocs(img: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_nocs` (8- or 16-bit) -> float32 ``(3, H, W)`` in [0, 1]."""
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    return (img.astype(np.float32) / scale).transpose(2, 0, 1).copy()


def write_frame(
    folder: str | Path, im_id: int, frame: Frame, *, write_depth: bool = True
) -> dict[str, Any]:
    """Write one frame's images into an object folder; return its record (GT, camera, info).

    The record is not written here (see :func:`write_dataset`, which writes it last).
    """
    folder = Path(folder)
    bits = frame.bits or 16
    levels = 2**bits - 1
    dtype = np.uint8 if bits == 8 else np.uint16
    for k, suffix in enumerate(ANGLE_SUFFIXES):
        img = _quantise_hwc(frame.quad[k], levels, 0.0, levels, dtype, bgr=True)
        _write_png(folder / "pol" / f"{im_id:06d}_{suffix}.png", img, _PNG_NOISY)
    _write_png(folder / "mask" / f"{im_id:06d}.png", frame.mask.astype(np.uint8) * 255)
    _write_png(
        folder / "mask_visib" / f"{im_id:06d}.png",
        frame.mask_visib.astype(np.uint8) * 255,
    )
    _write_png(
        folder / "gt_normals_visib" / f"{im_id:06d}.png",
        encode_normals(frame.normals, frame.mask_visib, bgr=True),
    )
    _write_png(
        folder / "gt_nocs_visib" / f"{im_id:06d}.png",
        encode_nocs(frame.nocs, frame.mask_visib, bgr=True),
    )
    if write_depth:
        depth = np.round(frame.depth * 1000.0 / DEPTH_SCALE)
        _write_png(
            folder / "depth" / f"{im_id:06d}.png",
            np.clip(depth, 0, 65535).astype(np.uint16),
        )
    return {
        "scene_gt": {
            "obj_id": int(frame.obj_id),
            "R": frame.R.reshape(-1).tolist(),
            "t": frame.t.tolist(),
        },
        "scene_camera": {
            "K": frame.K.reshape(-1).tolist(),
            "depth_scale": DEPTH_SCALE,
            "bits": int(bits),
        },
        "scene_gt_info": {
            "bbox_obj": [int(v) for v in frame.bbox_obj],
            "bbox_visib": [int(v) for v in frame.bbox_visib],
            "px_count_all": int(frame.px_count_all),
            "px_count_visib": int(frame.px_count_visib),
            "px_count_valid": int(frame.px_count_all),
            "visib_fract": float(frame.visib_fract),
        },
    }


def frame_uniform(seed: int, obj: str, im_id: int, stream: int = 0) -> float:
    """A uniform number in ``[0, 1)`` that depends only on ``(seed, obj, im_id, stream)`` (a hash, not a draw).

    The split rule of :func:`make_split`: a frame's split follows from its own number, so adding
    frames to a dataset never moves the frames it already had. ``obj`` is the object's name
    (CRC-32, stable across processes and platforms); ``stream`` separates independent rules
    (0: train/test, 1: validation).

    Example:
        >>> u = frame_uniform(0, "cup", 7)
        >>> 0.0 <= u < 1.0, u == frame_uniform(0, "cup", 7) != frame_uniform(0, "cup", 8)
        (True, True)
    """
    return seed_from(seed, zlib.crc32(str(obj).encode()), im_id, stream) / 2.0**63


def _pick(ids: Sequence[int], fraction: float, seed: int, obj: str, stream: int, at_least_one: bool) -> list[int]:
    """The ids whose :func:`frame_uniform` is below ``fraction``; the lowest one when none is and ``at_least_one``."""
    u = {int(i): frame_uniform(seed, obj, int(i), stream) for i in ids}
    picked = [i for i, v in u.items() if v < fraction]
    if not picked and at_least_one and u:
        picked = [min(u, key=u.__getitem__)]
    return sorted(picked)


def split_validation(
    train_ids: Sequence[int], val_fraction: float, seed: int, obj: str
) -> tuple[list[int], list[int]]:
    """Split training frames into the frames to fit and the validation frames (the hash rule of :func:`make_split`).

    A frame is a validation frame when ``frame_uniform(seed, obj, im_id, 1) < val_fraction``; with
    more than one training frame at least one is chosen (the lowest number) and at least one stays
    for fitting. Used for datasets whose ``split.json`` has no ``"val"`` (real data).

    Args:
        train_ids: the object's training frame ids.
        val_fraction: expected fraction of them for validation, in ``[0, 1)``.
        seed: split seed; obj: object name.

    Returns:
        ``(fit, val)``: sorted, disjoint, together ``train_ids``.

    Example:
        >>> fit, val = split_validation(range(10), 0.2, seed=0, obj="cup")
        >>> sorted(fit + val) == list(range(10)), len(val) >= 1
        (True, True)
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    ids = sorted({int(i) for i in train_ids})
    val = _pick(ids, val_fraction, seed, obj, 1, at_least_one=val_fraction > 0 and len(ids) > 1)
    if len(val) == len(ids) > 1:  # keep a frame to fit: the one least inclined to validation
        val.remove(max(val, key=lambda i: frame_uniform(seed, obj, i, 1)))
    chosen = set(val)
    return [i for i in ids if i not in chosen], val


def make_split(
    num_frames: int, train_fraction: float, seed: int, obj: str, val_fraction: float = 0.0
) -> dict[str, list[int]]:
    """Train / validation / test ids of ``range(num_frames)``; each frame's split depends only on ``(seed, obj, im_id)``.

    A frame is a training frame when ``frame_uniform(seed, obj, im_id) < train_fraction`` (at
    least one when the fraction is > 0: the lowest number), else a test frame; the validation
    frames are then taken out of the training frames by :func:`split_validation`. Growing
    ``num_frames`` only adds frames: every earlier frame keeps its split (once the rule picks a
    frame by itself; the at-least-one fallback of a tiny dataset can move).

    Args:
        num_frames: frames of the object (ids ``0 .. num_frames - 1``).
        train_fraction: expected fraction of training frames (validation included), in ``[0, 1]``.
        seed: split seed.
        obj: object name.
        val_fraction: expected fraction of the training frames held out for validation, in ``[0, 1)``.

    Returns:
        ``{"train": fit ids, "val": validation ids, "test": test ids}``: sorted, disjoint, together
        ``range(num_frames)``.

    Example:
        >>> s = make_split(20, 0.5, seed=0, obj="cup", val_fraction=0.2)
        >>> sorted(s["train"] + s["val"] + s["test"]) == list(range(20)), len(s["val"]) >= 1
        (True, True)
        >>> set(make_split(30, 0.5, 0, "cup", 0.2)["test"]) >= set(s["test"])  # growing only adds
        True
    """
    if num_frames < 0:
        raise ValueError(f"num_frames must be >= 0, got {num_frames}")
    if not 0.0 <= train_fraction <= 1.0:
        raise ValueError(f"split (train fraction) must be in [0, 1], got {train_fraction}")
    ids = range(int(num_frames))
    train = _pick(ids, train_fraction, seed, obj, 0, at_least_one=train_fraction > 0)
    fit, val = split_validation(train, val_fraction, seed, obj)
    chosen = set(train)
    return {"train": fit, "val": val, "test": [i for i in ids if i not in chosen]}


def with_validation(split: Mapping[str, Any], val_fraction: float) -> dict[str, Any]:
    """``split`` (of :func:`load_split`) with a ``"val"`` split: as it is when it has one, else taken from ``"train"``.

    For each object without ``"val"`` ids (real data, or a split written before validation
    splits), its validation frames are drawn from its training frames by :func:`split_validation`
    with the split's ``"seed"`` (0 when absent) and removed from ``"train"``; the test split is
    never touched. The input is not modified.

    Example:
        >>> s = with_validation({"train": {"cup": list(range(10))}, "test": {"cup": [10, 11]}}, 0.2)
        >>> sorted(s["train"]["cup"] + s["val"]["cup"]) == list(range(10)), s["test"]["cup"]
        (True, [10, 11])
    """
    seed = int(split.get("seed", 0))
    train, val = dict(split["train"]), dict(split.get("val", {}))
    for name in set(train) - set(val):
        train[name], val[name] = split_validation(train[name], val_fraction, seed, name)
    return {**split, "train": train, "val": val}


def load_split(root: str | Path) -> dict[str, Any]:
    """Read ``root/split.json`` -> ``{"train": {name: ids}, "test": {name: ids}}`` (+ ``"val"`` and the split's ``"seed"``, ... when written).

    ``"val"`` is optional (real data has none; :func:`with_validation` derives it from ``"train"``).
    """
    path = Path(root) / "split.json"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: split file not found (write it, or use split='all')"
        )
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: invalid JSON ({err})") from err
    for key in ("train", "test", "val"):
        if (key != "val" or key in data) and not isinstance(data.get(key), dict):
            raise ValueError(
                f"{path}: missing key {key!r} (a mapping object name -> image ids)"
            )
    return data


_WORKER: dict[str, Any] = {}


def _init_worker(
    objects: list[ObjectModel],
    camera: Camera,
    config: SceneConfig,
    seed: int,
    root: str,
    write_depth: bool,
) -> None:
    _WORKER.update(
        objects=objects,
        camera=camera,
        config=config,
        seed=seed,
        root=root,
        write_depth=write_depth,
    )


def _init_pool_worker(*args: Any) -> None:
    """Worker-process initialiser: one torch thread per process (the processes fill the cores)."""
    import torch

    torch.set_num_threads(1)
    _init_worker(*args)


def _render_task(task: tuple[int, int]) -> tuple[int, int]:
    k, im_id = task
    w = _WORKER
    obj = w["objects"][k]
    folder = Path(w["root"]) / obj.name
    frame = render_frame(
        obj, seed=(w["seed"], obj.obj_id, im_id), camera=w["camera"], config=w["config"]
    )
    record = write_frame(folder, im_id, frame, write_depth=w["write_depth"])
    _write_json_atomic(folder / ".frames" / f"{im_id:06d}.json", record)
    return k, im_id


def _frame_done(folder: Path, im_id: int) -> bool:
    if not (folder / ".frames" / f"{im_id:06d}.json").is_file():
        return False
    names = [f"pol/{im_id:06d}_{s}.png" for s in ANGLE_SUFFIXES]
    names += [
        f"{d}/{im_id:06d}.png"
        for d in ("mask_visib", "gt_normals_visib", "gt_nocs_visib")
    ]
    return all((folder / n).is_file() for n in names)


def _finalise_folder(folder: Path, num_frames: int) -> None:
    """Merge the per-frame records into scene_gt / scene_camera / scene_gt_info (atomically)."""
    gt, cam, info = {}, {}, {}
    for im_id in range(num_frames):
        rec = json.loads((folder / ".frames" / f"{im_id:06d}.json").read_text())
        g = rec["scene_gt"]
        gt[im_id] = [
            {
                "obj_id": g["obj_id"],
                "R": np.asarray(g["R"]).reshape(3, 3),
                "t": np.asarray(g["t"]),
            }
        ]
        c = dict(rec["scene_camera"])
        c["K"] = np.asarray(c["K"]).reshape(3, 3)
        cam[im_id] = c
        info[im_id] = [rec["scene_gt_info"]]
    for name, saver, data in (
        ("scene_gt.json", lambda p, d: save_scene_gt(p, d, unit="m"), gt),
        ("scene_camera.json", save_scene_camera, cam),
        ("scene_gt_info.json", save_scene_gt_info, info),
    ):
        tmp = folder / f".{name}.tmp"
        saver(tmp, data)
        os.replace(tmp, folder / name)


def _write_models(root: Path, objects: list[ObjectModel]) -> None:
    models = root / "models"
    models.mkdir(parents=True, exist_ok=True)
    # keep the entries of objects rendered into this root by earlier calls
    existing = models / "models_info.json"
    infos = dict(load_models_info(existing)) if existing.is_file() else {}
    for obj in objects:
        path = models / f"obj_{obj.obj_id:06d}.ply"
        if not path.is_file():
            mesh_mm = obj.mesh.copy()
            mesh_mm.apply_scale(1000.0)
            tmp = models / f".obj_{obj.obj_id:06d}.tmp.ply"
            mesh_mm.export(tmp)
            os.replace(tmp, path)
        m = obj.material
        material = {f.name: getattr(m, f.name) for f in fields(m)}
        ior = m.render_ior
        material["ior"] = [ior.real, ior.imag]
        infos[obj.obj_id] = {
            **obj.info,
            "name": obj.name,
            "eta": obj.eta,
            "material": material,
        }
    tmp = models / ".models_info.json.tmp"
    save_models_info(tmp, infos)
    os.replace(tmp, models / "models_info.json")


def _rendered_parts(root: Path) -> list[Path]:
    """What a render wrote into ``root``: fingerprint, split, models/ and the object folders (those with ``.frames/``)."""
    if not root.is_dir():
        return []
    parts = [root / name for name in (FINGERPRINT_FILE, "split.json", "models") if (root / name).exists()]
    return parts + sorted(p for p in root.iterdir() if (p / ".frames").is_dir())


def _value_at(fingerprint: Mapping[str, Any], key: str) -> str:
    value: Any = fingerprint
    for part in key.split("."):
        value = value.get(part, "(absent)") if isinstance(value, Mapping) else "(absent)"
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _claim_root(root: Path, fingerprint: dict[str, Any], overwrite: bool) -> None:
    """Check ``root`` against the render's fingerprint, clear it when ``overwrite`` and it differs, then store it.

    An empty root, or one rendered with the same settings, is kept (its objects' entries merged).
    A root rendered with other settings, or holding a render without a fingerprint (pppkit before
    fingerprints), raises :class:`DatasetMismatchError`, unless ``overwrite``: then everything a
    render wrote there (:func:`_rendered_parts`) is deleted first.
    """
    stored = load_fingerprint(root)
    ways_out = (
        "Render into another folder (pppkit-render: another data.name=...; write_dataset: another root), "
        "or replace this dataset (data.overwrite=true; write_dataset(..., overwrite=True)): its render is "
        "deleted and rendered afresh."
    )
    problem = None
    if stored is None and _rendered_parts(root):
        problem = (
            f"{root}: holds a rendered dataset without {FINGERPRINT_FILE} (written by a pppkit without "
            f"fingerprints): what rendered it cannot be checked. Read it as it is with data=layout "
            f"data.root={root}. {ways_out}"
        )
    keys = fingerprint_diff(stored, fingerprint) if stored is not None else []
    if keys:
        changes = ", ".join(f"{k}: {_value_at(stored, k)} -> {_value_at(fingerprint, k)}" for k in keys[:8])
        more = f" (and {len(keys) - 8} more)" if len(keys) > 8 else ""
        problem = (
            f"{root}: this dataset was rendered with other settings; the keys that differ "
            f"(stored -> asked): {changes}{more}. {ways_out}"
        )
    if problem is not None:
        if not overwrite:
            raise DatasetMismatchError(problem)
        for part in _rendered_parts(root):
            if part.is_dir():
                shutil.rmtree(part)
            else:
                part.unlink()
        stored = None
    merged = dict(fingerprint)
    if stored is not None:
        merged["objects"] = {**stored.get("objects", {}), **fingerprint["objects"]}
    root.mkdir(parents=True, exist_ok=True)
    _write_json_atomic(root / FINGERPRINT_FILE, {"hash": fingerprint_hash(merged), "fingerprint": merged}, indent=1)


def write_dataset(
    root: str | Path,
    objects: Sequence[str | ObjectModel | Mapping[str, Any]] | str | None = None,
    num_frames: int = 100,
    seed: int = 0,
    workers: int = 0,
    split: float = 0.1,
    *,
    val_fraction: float = 0.1,
    camera: Camera | Mapping[str, Any] | None = None,
    config: SceneConfig | Mapping[str, Any] | None = None,
    write_depth: bool = True,
    overwrite: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Render a simulated dataset in the PPP-Net layout (resumable, atomic per frame, parallel).

    Frame ``im_id`` of object ``obj`` uses the seed ``(seed, obj.obj_id, im_id)``, so the content
    does not depend on ``workers`` nor on interruptions: a re-run skips completed frames and
    re-renders incomplete ones identically. The split file (:func:`make_split`) holds about
    ``split`` of each object's frames for training (paper: 10 %), ``val_fraction`` of those
    moved to ``"val"`` for model selection, and the rest for testing; a frame's split depends only
    on ``(seed, object name, im_id)``, so rendering more frames later only adds frames. Objects
    rendered into ``root`` by earlier calls keep their splits.

    ``root/fingerprint.json`` records what rendered the dataset (:mod:`pppkit.data.fingerprint`:
    renderer version, camera, scene config, seed, split fractions, depth, each object's mesh and
    material). A later call with other settings for an object the root holds raises
    :class:`~pppkit.data.fingerprint.DatasetMismatchError` naming the keys that differ, and so
    does a root rendered without a fingerprint; ``overwrite=True`` deletes that render first and
    renders afresh.

    Args:
        root: output folder.
        objects: zoo names, :class:`ObjectModel` or mesh config mappings (default: all six).
        num_frames: frames per object.
        seed: global seed.
        workers: worker processes (0 = in this process).
        split: training fraction per object (validation frames included).
        val_fraction: fraction of the training frames held out for validation, in ``[0, 1)``.
        camera: :class:`Camera` or a mapping of its fields (default: the paper's camera).
        config: :class:`SceneConfig` or a mapping of its fields (bits, noise, clutter, ...).
        write_depth: also write ``depth/`` (BOP 16-bit depth).
        overwrite: replace a render of ``root`` made with other settings (or without a fingerprint)
            instead of raising; a render with the same settings is kept either way.
        progress: show a tqdm progress bar.

    Returns:
        Summary ``{"root", "rendered", "skipped", "objects", "num_frames"}``.

    Raises:
        DatasetMismatchError: ``root`` holds a render with other settings (or an unchecked one) and not ``overwrite``.

    Example:
        >>> import tempfile
        >>> from pppkit.sim import DEFAULT_CAMERA
        >>> out = write_dataset(tempfile.mkdtemp(), ["can"], num_frames=2, camera=DEFAULT_CAMERA.scaled(0.1), progress=False)
        >>> out["rendered"], out["skipped"]
        (2, 0)
    """
    root = Path(root)
    if num_frames < 0:
        raise ValueError(f"num_frames must be >= 0, got {num_frames}")
    if workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}")
    make_split(0, split, seed, "", val_fraction)  # check the fractions before rendering
    camera = Camera.from_any(camera)
    config = SceneConfig.from_any(config)
    objs = resolve_objects(objects)
    _claim_root(root, render_fingerprint(objs, camera, config, seed, split, val_fraction, write_depth), overwrite)
    _write_models(root, objs)
    todo, skipped = [], 0
    for k, obj in enumerate(objs):
        folder = root / obj.name
        for sub in (
            "pol",
            "mask",
            "mask_visib",
            "gt_normals_visib",
            "gt_nocs_visib",
            "depth",
            ".frames",
        ):
            (folder / sub).mkdir(parents=True, exist_ok=True)
        for im_id in range(num_frames):
            if _frame_done(folder, im_id):
                skipped += 1
            else:
                todo.append((k, im_id))
    bar = tqdm(total=len(todo), desc="render", unit="frame", disable=not progress)
    init = (objs, camera, config, seed, str(root), write_depth)
    if workers == 0 or len(todo) <= 1:
        _init_worker(*init)
        for task in todo:
            _render_task(task)
            bar.update()
    else:
        ctx = (
            mp.get_context("fork")
            if "fork" in mp.get_all_start_methods()
            else mp.get_context()
        )
        with ctx.Pool(workers, initializer=_init_pool_worker, initargs=init) as pool:
            for _ in pool.imap_unordered(_render_task, todo, chunksize=1):
                bar.update()
    bar.close()
    split_data: dict[str, Any] = {"train": {}, "val": {}, "test": {}}
    if (
        root / "split.json"
    ).is_file():  # keep the splits of objects rendered by earlier calls
        split_data = {"val": {}, **load_split(root)}
    split_data.update(train_fraction=split, val_fraction=val_fraction, seed=seed)
    for obj in objs:
        _finalise_folder(root / obj.name, num_frames)
        for key, ids in make_split(num_frames, split, seed, obj.name, val_fraction).items():
            split_data[key][obj.name] = ids
    _write_json_atomic(root / "split.json", split_data)
    return {
        "root": str(root),
        "rendered": len(todo),
        "skipped": skipped,
        "objects": [o.name for o in objs],
        "num_frames": num_frames,
    }
