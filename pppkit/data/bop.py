"""The BOP dataset layout: write a pppkit dataset for the BOP toolkit, read BOP scenes back.

:func:`write_bop_dataset` turns a dataset in pppkit's on-disk layout (:mod:`pppkit.data.layout`,
simulated by :func:`~pppkit.data.write_dataset`) into the layout the BOP toolkit evaluates::

    out/
      camera.json                        fx, fy, cx, cy, width, height, depth_scale (of the first frame)
      models/, models_eval/              models_info.json (mm) + obj_{obj_id:06d}.ply (mm); the toolkit
                                         scores with models_eval/
      test_targets_bop19.json            every instance of the written "test" split
      <split>/<scene_id:06d>/            scene_id = obj_id: one object folder is one scene
        rgb/{im_id:06d}.png              unpolarised intensity, the mean of the four polarised images
        pol/{im_id:06d}_{0,45,90,135}.png  the polarised images (pppkit's own; the toolkit ignores it)
        mask/{im_id:06d}_{gt_id:06d}.png, mask_visib/, gt_normals_visib/, gt_nocs_visib/
                                         per instance (gt_id: index in scene_gt.json; the dense maps
                                         in pppkit's encodings, :mod:`pppkit.data.layout`)
        depth/{im_id:06d}.png            where the source has depth (mm = value * depth_scale)
        scene_gt.json (mm), scene_camera.json, scene_gt_info.json

Image ids stay pppkit's, so a results CSV of ``pppkit-eval`` (scene_id = obj_id, im_id) scores
against this dataset as written. A frame may hold several instances (the target and its
companions, :attr:`pppkit.sim.SceneConfig.companions`, once :func:`~pppkit.data.annotate_dataset`
has made their maps). :func:`load_bop_scene` reads a BOP scene folder back (poses in metres,
``K``, boxes, masks); :func:`bop_split` lists a BOP dataset's training and test images for
:class:`~pppkit.data.BopPolarDataset`.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pppkit._errors import MissingFileError
from pppkit.io import (
    load_models_info,
    load_scene_camera,
    load_scene_gt,
    load_scene_gt_info,
    save_scene_camera,
    save_scene_gt,
    save_scene_gt_info,
)

from .layout import ANGLE_SUFFIXES, DEPTH_DIR, MASK_DIR, MASK_VISIB_DIR, NOCS_DIR, NORMALS_DIR, POL_DIR, read_image
from .splits import load_split

__all__ = ["BOP_TARGETS", "bop_split", "load_bop_scene", "load_bop_targets", "write_bop_dataset"]

BOP_TARGETS = "test_targets_bop19.json"  # the toolkit's default targets file name


def _write_image(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), rgb[..., ::-1] if rgb.ndim == 3 else rgb):
        raise OSError(f"{path}: cannot write image")


def _copy(src: Path, dst: Path) -> None:
    if not src.is_file():
        raise MissingFileError(f"{src}: file not found")
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)


def _unpolarised(pol: Sequence[np.ndarray]) -> np.ndarray:
    """Mean of the four polarised images, rounded back to their integer type."""
    mean = np.mean(np.stack([p.astype(np.float64) for p in pol]), axis=0)
    return np.round(mean).astype(pol[0].dtype)


def _scene_id(gt: dict[int, list[dict[str, Any]]], ids: Sequence[int], folder: Path) -> int:
    """The folder's object (every frame's first instance; the others are its companions)."""
    obj_ids = sorted({int(gt[i][0]["obj_id"]) for i in ids})
    if len(obj_ids) != 1:
        raise ValueError(f"{folder}: a BOP scene is one object folder with one obj_id, got obj_ids {obj_ids}")
    return obj_ids[0]


def _instance_map(folder: Path, kind: str, im_id: int, k: int, count: int) -> Path:
    """A stored map of instance ``k``: BOP's per-instance name, or the per-frame name of a single-instance frame."""
    path = folder / kind / f"{im_id:06d}_{k:06d}.png"
    return path if path.is_file() or count > 1 else folder / kind / f"{im_id:06d}.png"


def _copy_frame(folder: Path, im_id: int, scene: Path, count: int) -> list[np.ndarray]:
    """Copy one frame's polarised images, per-instance maps and depth into a BOP scene, add its ``rgb``; return the images."""
    pol_paths = [folder / POL_DIR / f"{im_id:06d}_{a}.png" for a in ANGLE_SUFFIXES]
    pol = [read_image(p) for p in pol_paths]
    for src in pol_paths:
        _copy(src, scene / POL_DIR / src.name)
    _write_image(scene / "rgb" / f"{im_id:06d}.png", _unpolarised(pol))
    for k in range(count):
        for kind in (MASK_DIR, MASK_VISIB_DIR, NORMALS_DIR, NOCS_DIR):
            src = _instance_map(folder, kind, im_id, k, count)
            if kind == MASK_VISIB_DIR and not src.is_file():
                raise MissingFileError(
                    f"{src}: no visible mask of instance {k} of image {im_id}; make the maps with pppkit-annotate"
                )
            if src.is_file():
                _copy(src, scene / kind / f"{im_id:06d}_{k:06d}.png")
    depth = folder / DEPTH_DIR / f"{im_id:06d}.png"
    if depth.is_file():
        _copy(depth, scene / DEPTH_DIR / depth.name)
    return pol


def write_bop_dataset(
    root: str | Path,
    out: str | Path,
    splits: Sequence[str] = ("test",),
    objects: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Write a dataset in pppkit's layout as a BOP dataset (layout in the module docstring).

    Args:
        root: pppkit dataset (``split.json``, ``models/``, one folder per object with
            ``scene_gt.json`` in metres, ``scene_camera.json``, ``scene_gt_info.json``, ``pol/``,
            ``mask_visib/`` and optionally ``mask/`` and ``depth/``).
        out: BOP dataset folder to write (name it like the results files' dataset part, see
            :func:`pppkit.io.bop_dataset_name`).
        splits: splits of ``split.json`` to write, each as ``out/<split>/``.
        objects: object folder names (default: every object of each split).

    Returns:
        ``{"root": out, "scenes": {split: {object name: scene_id}}, "images": count, "targets": count}``.

    Raises:
        ValueError: a split missing from ``split.json``, an object folder whose frames start with
            different obj_ids, two folders of one obj_id, a frame whose ``scene_gt_info.json`` does
            not describe every instance (run :func:`~pppkit.data.annotate_dataset` first).
        FileNotFoundError: a file the BOP layout needs (named).

    Example:
        >>> import tempfile
        >>> from pppkit.data import write_dataset
        >>> from pppkit.sim import DEFAULT_CAMERA
        >>> src = tempfile.mkdtemp()
        >>> _ = write_dataset(src, ["can"], num_frames=2, train_fraction=0.5, camera=DEFAULT_CAMERA.scaled(0.1), progress=False)
        >>> summary = write_bop_dataset(src, tempfile.mkdtemp(), splits=("train", "test"))
        >>> summary["scenes"], summary["images"]
        ({'train': {'can': 3}, 'test': {'can': 3}}, 2)
    """
    root, out = Path(root), Path(out)
    split_data = load_split(root)
    for split in splits:
        if split not in split_data or not isinstance(split_data[split], dict):
            raise ValueError(f"splits: {split!r} is not a split of {root / 'split.json'}")
    _write_models(root, out)
    scenes: dict[str, dict[str, int]] = {}
    targets: list[dict[str, int]] = []
    camera: dict[str, float] | None = None
    images = 0
    for split in splits:
        names = sorted(split_data[split]) if objects is None else list(objects)
        scenes[split] = {}
        for name in names:
            if name not in split_data[split]:
                raise ValueError(f"objects: {name!r} has no {split!r} frames in {root / 'split.json'}")
            ids = sorted(int(i) for i in split_data[split][name])
            if not ids:
                continue
            scene_id, frame_camera = _write_scene(root / name, ids, out / split, split, set(scenes[split].values()))
            scenes[split][name] = scene_id
            camera = camera or frame_camera
            if split == "test":
                targets += _targets(root / name, ids, scene_id)
            images += len(ids)
    if camera is not None:
        (out / "camera.json").write_text(json.dumps(camera, indent=2) + "\n")
    if "test" in splits:
        (out / BOP_TARGETS).write_text(json.dumps(targets, indent=2) + "\n")
    return {"root": str(out), "scenes": scenes, "images": images, "targets": len(targets)}


def _targets(folder: Path, ids: Sequence[int], scene_id: int) -> list[dict[str, int]]:
    """BOP test targets of a folder's images: one per (image, object) with its instance count."""
    gt = load_scene_gt(folder / "scene_gt.json", unit="m")
    out = []
    for im_id in ids:
        counts: dict[int, int] = {}
        for entry in gt[im_id]:
            counts[int(entry["obj_id"])] = counts.get(int(entry["obj_id"]), 0) + 1
        out += [{"im_id": im_id, "inst_count": n, "obj_id": o, "scene_id": scene_id} for o, n in sorted(counts.items())]
    return out


def _write_models(root: Path, out: Path) -> None:
    """Copy ``models_info.json`` and the meshes into ``models/`` and ``models_eval/``."""
    infos = load_models_info(root / "models" / "models_info.json")
    for models in ("models", "models_eval"):
        _copy(root / "models" / "models_info.json", out / models / "models_info.json")
        for obj_id in infos:
            _copy(root / "models" / f"obj_{obj_id:06d}.ply", out / models / f"obj_{obj_id:06d}.ply")


def _write_scene(
    folder: Path, ids: list[int], split_dir: Path, split: str, taken: set[int]
) -> tuple[int, dict[str, float]]:
    """Write one object folder's images ``ids`` as the BOP scene of its obj_id under ``split_dir``;
    returns the scene id and the ``camera.json`` of its first frame."""
    gt = load_scene_gt(folder / "scene_gt.json", unit="m")
    info = load_scene_gt_info(folder / "scene_gt_info.json")
    cams = load_scene_camera(folder / "scene_camera.json")
    missing = [i for i in ids if i not in gt or i not in cams or i not in info]
    if missing:
        raise ValueError(
            f"{folder}: images {missing} of {split!r} lack scene_gt.json, scene_camera.json or scene_gt_info.json entries"
        )
    scene_id = _scene_id(gt, ids, folder)
    if scene_id in taken:
        raise ValueError(f"{folder}: obj_id {scene_id} is already the scene of another folder in {split!r}")
    scene = split_dir / f"{scene_id:06d}"
    camera: dict[str, float] = {}
    for im_id in ids:
        if len(info[im_id]) != len(gt[im_id]):
            raise ValueError(
                f"{folder / 'scene_gt_info.json'}: image {im_id} has {len(info[im_id])} entries for "
                f"{len(gt[im_id])} instances of scene_gt.json; make the maps and the info with pppkit-annotate"
            )
        pol = _copy_frame(folder, im_id, scene, len(gt[im_id]))
        camera = camera or _camera_json(cams[im_id], pol[0].shape)
    save_scene_gt(scene / "scene_gt.json", {i: gt[i] for i in ids}, unit="mm")
    save_scene_camera(scene / "scene_camera.json", {i: cams[i] for i in ids})
    save_scene_gt_info(scene / "scene_gt_info.json", {i: info[i] for i in ids})
    return scene_id, camera


def _camera_json(cam: dict[str, Any], image_shape: tuple[int, ...]) -> dict[str, float]:
    """BOP ``camera.json`` of a frame's ``scene_camera`` entry and image size."""
    K = cam["K"]
    return {
        "cx": float(K[0, 2]),
        "cy": float(K[1, 2]),
        "fx": float(K[0, 0]),
        "fy": float(K[1, 1]),
        "height": int(image_shape[0]),
        "width": int(image_shape[1]),
        "depth_scale": float(cam["depth_scale"]),
    }


def load_bop_scene(scene_dir: str | Path, *, masks: bool = True) -> dict[int, dict[str, Any]]:
    """Read one BOP scene folder: per image ``K``, ``depth_scale`` and its instances.

    Args:
        scene_dir: ``<dataset>/<split>/<scene_id:06d>`` with ``scene_gt.json`` (mm),
            ``scene_camera.json``, ``scene_gt_info.json`` and ``mask*/{im_id:06d}_{gt_id:06d}.png``.
        masks: also read ``mask`` and ``mask_visib`` (bool ``(H, W)``; None where a file is absent).

    Returns:
        ``{im_id: {"K": (3, 3), "depth_scale": float, "objects": [{"obj_id", "R" (3, 3), "t" (3,)
        metres, "bbox_obj", "bbox_visib" (4,) xywh, "visib_fract", "px_count_*", "mask", "mask_visib"}]}}``.

    Raises:
        ValueError: an image whose instance count differs between ``scene_gt.json`` and
            ``scene_gt_info.json``, or without a camera.
    """
    scene = Path(scene_dir)
    gt = load_scene_gt(scene / "scene_gt.json", unit="mm")
    info = load_scene_gt_info(scene / "scene_gt_info.json")
    cams = load_scene_camera(scene / "scene_camera.json")
    out = {}
    for im_id, objs in gt.items():
        if len(info.get(im_id, [])) != len(objs):
            raise ValueError(
                f"{scene / 'scene_gt_info.json'}: image {im_id} has {len(info.get(im_id, []))} entries, scene_gt.json {len(objs)}"
            )
        if im_id not in cams:
            raise ValueError(f"{scene / 'scene_camera.json'}: no camera for image {im_id}")
        entries = []
        for k, obj in enumerate(objs):
            entry = {**info[im_id][k], **obj}
            if masks:
                for kind in ("mask", "mask_visib"):
                    path = scene / kind / f"{im_id:06d}_{k:06d}.png"
                    entry[kind] = read_image(path) > 0 if path.is_file() else None
            entries.append(entry)
        out[im_id] = {"K": cams[im_id]["K"], "depth_scale": cams[im_id]["depth_scale"], "objects": entries}
    return out


def load_bop_targets(path: str | Path) -> list[dict[str, int]]:
    """Read a BOP test targets file (``test_targets_bop19.json``): ``[{"scene_id", "im_id", "obj_id", "inst_count"}]``.

    Raises:
        ValueError: corrupt JSON or an entry without one of the four integer keys (named).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: invalid JSON ({err})") from err
    if not isinstance(data, list):
        raise ValueError(f"{path}: a targets file is a list of entries, got {type(data).__name__}")
    out = []
    for k, entry in enumerate(data):
        keys = ("scene_id", "im_id", "obj_id", "inst_count")
        if not isinstance(entry, dict) or any(not isinstance(entry.get(key), int) for key in keys):
            raise ValueError(f"{path}: entry {k} must hold integer {', '.join(keys)}, got {entry!r}")
        out.append({key: int(entry[key]) for key in keys})
    return out


def bop_split(
    root: str | Path, train_split: str = "train", test_split: str = "test", targets_file: str | None = BOP_TARGETS
) -> dict[str, Any]:
    """The training and test images of a BOP dataset, in the form of ``split.json`` (:func:`~pppkit.data.load_split`).

    Scene keys are the scene folders relative to ``root`` (``"train/000001"``).

    Args:
        root: the BOP dataset (``<split>/<scene_id:06d>/scene_gt.json``).
        train_split: the folder of the training scenes (every image of ``scene_gt.json``).
        test_split: the folder of the test scenes.
        targets_file: the targets file under ``root`` that picks the test images (``None`` or absent:
            every image of ``test_split``).

    Returns:
        ``{"train": {scene: ids}, "test": {scene: ids}, "seed": 0}``.

    Raises:
        FileNotFoundError: a split folder without scenes.
        ValueError: a target naming a scene or image that ``test_split`` does not hold.
    """
    root = Path(root)
    out: dict[str, Any] = {"seed": 0}
    for key, folder in (("train", train_split), ("test", test_split)):
        scenes = sorted(p.parent for p in (root / folder).glob("*/scene_gt.json"))
        if not scenes:
            raise MissingFileError(f"{root / folder}: no BOP scenes (<scene_id:06d>/scene_gt.json) in the {key} split")
        out[key] = {f"{folder}/{p.name}": sorted(load_scene_gt(p / "scene_gt.json", unit="mm")) for p in scenes}
    if targets_file is not None and (root / targets_file).is_file():
        picked: dict[str, set[int]] = {}
        held = {name: set(ids) for name, ids in out["test"].items()}
        for t in load_bop_targets(root / targets_file):
            name = f"{test_split}/{t['scene_id']:06d}"
            if t["im_id"] not in held.get(name, ()):
                raise ValueError(
                    f"{root / targets_file}: scene {t['scene_id']} image {t['im_id']} is not in {root / name}"
                )
            picked.setdefault(name, set()).add(t["im_id"])
        out["test"] = {name: sorted(ids) for name, ids in sorted(picked.items())}
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m pppkit.data.bop ROOT OUT [--splits test ...] [--objects cup ...]``: write and print the summary."""
    import argparse

    parser = argparse.ArgumentParser(description="Write a pppkit dataset in the BOP layout (for the BOP toolkit).")
    parser.add_argument("root", help="pppkit dataset folder (e.g. data_cache/sim)")
    parser.add_argument("out", help="BOP dataset folder to write, named as the results files' dataset (e.g. bop/sim)")
    parser.add_argument("--splits", nargs="+", default=["test"], help="splits of split.json to write (default: test)")
    parser.add_argument("--objects", nargs="+", default=None, help="object folders (default: all of each split)")
    args = parser.parse_args(argv)
    print(json.dumps(write_bop_dataset(args.root, args.out, args.splits, args.objects)))


if __name__ == "__main__":
    main()
