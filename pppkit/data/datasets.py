"""Datasets of ROI samples (the batch-sample dict of ``docs/architecture.md``): on-disk layout and on-the-fly.

Both datasets turn a full frame (quadruplet, visible mask, normals, NOCS, pose, K, box) into an
ROI sample with :func:`make_sample`: a square ROI around the box (dynamic zoom-in when training,
the GT or detected box with optional jitter at test), the quadruplet cropped to ``in_size``, the
targets made at ``out_size`` (by default each cell's covered fraction and coverage-weighted
NOCS/normals; :attr:`~pppkit.geometry.RoiConfig.targets`), the ROI's own
intrinsics, the 2D coordinate map, allocentric rotation, SITE, model points and padded symmetries.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset, get_worker_info

from pppkit._errors import MissingFileError
from pppkit.geometry import RoiConfig, clip_window
from pppkit.io import (
    best_detection,
    load_bop_detections,
    load_models_info,
    load_scene_camera,
    load_scene_gt,
    load_scene_gt_info,
)
from pppkit.sim import Camera, ObjectModel, SceneConfig, render_frame, resolve_objects

from .augment import PhotometricAugment
from .cache import FrameCache
from .reader import decode_frame, load_object_meta, load_pred_boxes, read_frame
from .samples import ObjectMeta, make_sample, pad_object_metas
from .sampling import seed_from
from .splits import load_split

__all__ = ["PolarPoseDataset", "SimulatedPolarDataset"]


@dataclass(frozen=True)
class _IndexOptions:
    """What :class:`PolarPoseDataset` needs to index the instances of its object folders."""

    infos: Mapping[int, Any]
    infos_path: Path
    models_root: Path
    detections: Any
    bop_dets: Any
    scene_gt_unit: str
    camera: Any
    num_points: int
    etas: Mapping[str, float] | None
    sym_max_step: float
    min_visib_fract: float


class _RoiDataset(Dataset):
    """Shared ROI options, per-sample seeding and the photometric augmentation of training samples."""

    def __init__(
        self,
        in_size: int,
        out_size: int,
        padding: float,
        train: bool,
        zoom_scale: tuple[float, float],
        zoom_shift: float,
        bbox_jitter: float,
        seed: int,
        augment: PhotometricAugment | Mapping[str, Any] | None = None,
        targets: str = "coverage",
    ) -> None:
        self.roi = RoiConfig(in_size, out_size, padding, zoom_scale, zoom_shift, bbox_jitter, targets)
        self.train, self.seed = bool(train), int(seed)
        if augment is not None and not self.train:
            raise ValueError("augment applies to training samples only, got an augment with train=False")
        self.augment = PhotometricAugment.from_any(augment)
        self._calls = 0

    def __getitem__(self, key: int | tuple[int, int]) -> dict[str, Tensor]:
        """Sample ``key``: an index, or an ``(index, epoch)`` key of :class:`~pppkit.data.sampling.EpochSampler`."""
        if isinstance(key, tuple):
            if len(key) != 2:
                raise KeyError(f"a sample key is an index or (index, epoch), got {key!r}")
            index, epoch = int(key[0]), int(key[1])
        else:
            index, epoch = int(key), None
        if not 0 <= index < len(self):
            raise IndexError(f"index {index} out of range for length {len(self)}")
        return self._item(index, epoch)

    def _item(self, index: int, epoch: int | None) -> dict[str, Tensor]:
        raise NotImplementedError

    def _generator(self, index: int, epoch: int | None) -> torch.Generator:
        """Per-sample generator of the augmentation.

        Test samples are fixed by (seed, index). Training samples add the epoch when the key gives
        one (:class:`~pppkit.data.sampling.EpochSampler`: a resumed epoch repeats exactly);
        otherwise the DataLoader worker's base seed (new every epoch, drawn from the loader's
        seeded ``generator``) and a per-process call counter (so persistent workers also change
        their draws between epochs), deterministic for a seeded loader.
        """
        state = [self.seed, index]
        if self.train and epoch is not None:
            state += [1, epoch]
        elif self.train:
            info = get_worker_info()
            base = (info.seed - info.id) if info is not None else 0
            state += [0, base % (2**63), self._calls]
            self._calls += 1
        return torch.Generator().manual_seed(seed_from(*state))

    def _sample(
        self,
        *arrays: Any,
        index: int,
        scene_id: int,
        im_id: int,
        epoch: int | None,
        origin: tuple[int, int] = (0, 0),
        image_size: tuple[int, int] | None = None,
    ) -> dict[str, Tensor]:
        """:func:`make_sample` of ``arrays`` (its positional inputs; a window of the frame at ``origin``) with this dataset's ROI options."""
        generator = self._generator(index, epoch)
        sample = make_sample(
            *arrays,
            roi=self.roi,
            zoom_in=self.train,
            generator=generator,
            scene_id=scene_id,
            im_id=im_id,
            origin=origin,
            image_size=image_size,
        )
        if self.augment is None:
            return sample
        return {**sample, "quad": self.augment(sample["quad"], generator)}

    def _window(self, bbox: np.ndarray) -> tuple[int, int, int, int]:
        """:func:`~pppkit.data.samples.roi_window` of ``bbox`` with this dataset's ROI options."""
        return self.roi.window(bbox, zoom_in=self.train)


def _as_tensor(a: np.ndarray, dtype: torch.dtype = torch.float32) -> Tensor:
    return torch.from_numpy(np.ascontiguousarray(a)).to(dtype)


class PolarPoseDataset(_RoiDataset):
    """ROI samples from a dataset in the PPP-Net layout (simulated by :func:`write_dataset` or real).

    Args:
        root: dataset folder (one sub-folder per object, see :mod:`pppkit.data.layout`).
        split: ``"train"``, ``"val"``, ``"test"`` (ids from ``root/split.json``; ``"val"`` only where it
            has one, see :func:`~pppkit.data.splits.with_validation`), ``"all"``, or a mapping object
            name -> image ids.
        objects: object folder names to use (default: every object of the split / all folders with ``scene_gt.json``).
        in_size / out_size / padding: ROI geometry (paper 256 -> 64, padding 1.5).
        train: dynamic zoom-in (default: ``split == "train"``).
        zoom_scale / zoom_shift: zoom-in ranges.
        bbox: ``"gt"`` (``bbox_visib`` of ``scene_gt_info.json``) or ``"pred"`` (``pred_bbox.json`` per
            object folder, or ``detections``).
        detections: with ``bbox="pred"``, a BOP detections JSON (:func:`~pppkit.io.load_bop_detections`,
            e.g. the challenge's default detections) used instead of ``pred_bbox.json``: each instance
            takes the highest-scoring box of its object (``category_id`` = obj_id) in its image, the
            scene id of an object folder being its obj_id.
        bbox_jitter: test-time box jitter (fraction of the box size).
        num_points: model points sampled per object (seeded).
        seed: seed for points and augmentation.
        augment: photometric augmentation of training samples (``train``): a
            :class:`~pppkit.data.augment.PhotometricAugment`, its config mapping, or ``None``.
        models_root: folder with ``models_info.json`` and ``obj_{id:06d}.ply`` (default ``root/models``).
        scene_gt_unit: unit of ``cam_t_m2c`` (``"m"``: PPP-Net layout; ``"mm"``: BOP).
        camera: camera when an object folder has no ``scene_camera.json`` (default: the paper's).
        etas: refractive index per object name overriding ``models_info``'s ``eta`` / the zoo's.
        sym_max_step: continuous symmetry discretisation.
        min_visib_fract: instances less visible than this, or with an empty box, are skipped (with a
            warning; listed in ``.skipped``).
        cache_bytes: byte budget of the in-memory cache of decoded frames (0 = off), or a
            :class:`~pppkit.data.cache.FrameCache` to share with other datasets.
        targets: ``"coverage"`` or ``"nearest"`` output-grid targets (:class:`~pppkit.geometry.RoiConfig`).

    Frame cache: each sample reads only the window of its frame that any ROI of it can reach
    (:func:`roi_window`), as stored in the PNGs (uint8 / uint16); with ``cache_bytes`` these
    windows are kept in memory (``.cache``), so each PNG is decoded once and later epochs read
    nothing from disk. Cached and uncached samples are bit-identical (the same window, decoded the
    same way); frames beyond the budget are read from disk every time (no eviction). With
    DataLoader workers each worker holds its own cache (and budget), kept across epochs only with
    ``persistent_workers=True``.

    ``pred_bbox.json`` maps image ids to a box ``[x, y, w, h]`` or ``{"bbox": [...], "score": s}`` (or a list
    of them: the highest score is used).
    """

    def __init__(
        self,
        root: str | Path,
        split: str | Mapping[str, Sequence[int]] = "train",
        objects: Sequence[str] | None = None,
        *,
        in_size: int = 256,
        out_size: int = 64,
        padding: float = 1.5,
        train: bool | None = None,
        zoom_scale: tuple[float, float] = (0.75, 1.25),
        zoom_shift: float = 0.25,
        bbox: str = "gt",
        detections: str | Path | None = None,
        bbox_jitter: float = 0.0,
        num_points: int = 1000,
        seed: int = 0,
        augment: PhotometricAugment | Mapping[str, Any] | None = None,
        models_root: str | Path | None = None,
        scene_gt_unit: str = "m",
        camera: Camera | Mapping[str, Any] | None = None,
        etas: Mapping[str, float] | None = None,
        sym_max_step: float = 0.01,
        min_visib_fract: float = 0.0,
        cache_bytes: int | FrameCache = 0,
        targets: str = "coverage",
    ) -> None:
        super().__init__(
            in_size,
            out_size,
            padding,
            split == "train" if train is None else train,
            zoom_scale,
            zoom_shift,
            bbox_jitter,
            seed,
            augment=augment,
            targets=targets,
        )
        self.root = Path(root)
        if not self.root.is_dir():
            raise MissingFileError(f"{self.root}: dataset folder not found")
        if bbox not in ("gt", "pred"):
            raise ValueError(f"bbox must be 'gt' or 'pred', got {bbox!r}")
        if detections is not None and bbox != "pred":
            raise ValueError(
                f"detections={str(detections)!r} are test boxes: pass bbox='pred' with them (got bbox={bbox!r})"
            )
        bop_dets = load_bop_detections(detections) if detections is not None else None
        self.split, self.bbox = split, bbox
        split_ids = self._split_ids(split)
        self.cache = cache_bytes if isinstance(cache_bytes, FrameCache) else FrameCache(cache_bytes)
        models_root = Path(models_root) if models_root is not None else self.root / "models"
        infos_path = models_root / "models_info.json"
        names = self._object_names(objects, split_ids)
        if not infos_path.is_file():
            raise MissingFileError(f"{infos_path}: models_info.json not found (needed for extents, symmetries)")
        opts = _IndexOptions(
            infos=load_models_info(infos_path),
            infos_path=infos_path,
            models_root=models_root,
            detections=detections,
            bop_dets=bop_dets,
            scene_gt_unit=scene_gt_unit,
            camera=camera,
            num_points=num_points,
            etas=etas,
            sym_max_step=sym_max_step,
            min_visib_fract=min_visib_fract,
        )
        self.frames: list[dict[str, Any]] = []
        self.skipped: list[tuple[str, int, int]] = []
        self.metas: dict[int, ObjectMeta] = {}
        self._folder_of: dict[int, Path] = {}
        for name in names:
            self._index_object(self.root / name, name, split_ids, opts)
        if self.skipped:
            warnings.warn(
                f"{self.root}: skipped {len(self.skipped)} object instances with an empty box or visib_fract < "
                f"{min_visib_fract} (listed in .skipped)",
                stacklevel=2,
            )
        pad_object_metas(list(self.metas.values()))

    def _object_names(
        self, objects: Sequence[str] | str | None, split_ids: Mapping[str, Sequence[int]] | None
    ) -> list[str]:
        """Object folders to use: ``objects``, else those of the split, else every folder with ``scene_gt.json``."""
        if objects is None:
            if split_ids is not None:
                objects = sorted(split_ids)
            else:
                objects = sorted(p.name for p in self.root.iterdir() if (p / "scene_gt.json").is_file())
        if isinstance(objects, str):
            objects = [objects]
        if not objects:
            raise ValueError(f"{self.root}: no object folders (with scene_gt.json) found")
        return list(objects)

    def _index_object(
        self, folder: Path, name: str, split_ids: Mapping[str, Sequence[int]] | None, opts: _IndexOptions
    ) -> None:
        """Append the instances of one object folder's frames in the split (None: all) to ``frames`` / ``skipped``."""
        if not folder.is_dir():
            raise MissingFileError(f"{folder}: object folder not found")
        gt = load_scene_gt(folder / "scene_gt.json", unit=opts.scene_gt_unit)
        info = load_scene_gt_info(folder / "scene_gt_info.json")
        cam_path = folder / "scene_camera.json"
        cams = load_scene_camera(cam_path) if cam_path.is_file() else {}
        preds = load_pred_boxes(folder) if self.bbox == "pred" and opts.bop_dets is None else {}
        ids = sorted(gt) if split_ids is None else split_ids.get(name)
        if ids is None:
            split = self.split if isinstance(self.split, str) else "given"
            raise ValueError(f"{self.root / 'split.json'}: no {split!r} ids for object {name!r}")
        for im_id in ids:
            if im_id not in gt:
                raise ValueError(f"{folder / 'scene_gt.json'}: image id {im_id} (from the split) is missing")
            if im_id not in info or len(info[im_id]) != len(gt[im_id]):
                raise ValueError(
                    f"{folder / 'scene_gt_info.json'}: image id {im_id} missing or its object count "
                    f"differs from scene_gt.json (instances without maps: make them with pppkit-annotate)"
                )
            for k, entry in enumerate(gt[im_id]):
                obj_id = entry["obj_id"]
                if not self._keeps(name, im_id, obj_id):
                    continue
                if obj_id not in opts.infos:
                    raise ValueError(
                        f"{opts.infos_path}: object id {obj_id} (from {folder / 'scene_gt.json'}) is missing"
                    )
                if obj_id not in self.metas:
                    self.metas[obj_id] = load_object_meta(
                        obj_id,
                        self._object_name(name, obj_id, opts.infos[obj_id]),
                        opts.infos[obj_id],
                        opts.models_root,
                        opts.num_points,
                        opts.etas,
                        opts.sym_max_step,
                    )
                box = self._instance_box(folder, info[im_id][k], obj_id, im_id, preds, opts)
                visib = float(info[im_id][k].get("visib_fract", 1.0))
                if visib < opts.min_visib_fract or min(box[2], box[3]) <= 0:
                    self.skipped.append((str(folder), im_id, k))
                    continue
                K = cams[im_id]["K"] if im_id in cams else Camera.from_any(opts.camera).K
                self.frames.append(
                    {
                        "folder": folder,
                        "im_id": im_id,
                        "index": k,
                        "obj_id": obj_id,
                        "R": entry["R"],
                        "t": entry["t"],
                        "K": K,
                        "bbox": np.asarray(box, dtype=np.float64),
                        "scene_id": self._scene_of(name, obj_id),
                    }
                )

    # the hooks a layout of other folders overrides (BopPolarDataset): PPP-Net's folder = one object = one scene

    def _keeps(self, name: str, im_id: int, obj_id: int) -> bool:
        """Whether the instance of ``obj_id`` in image ``im_id`` of folder ``name`` is a sample."""
        return True

    def _object_name(self, name: str, obj_id: int, info: Mapping[str, Any]) -> str:
        """The name of object ``obj_id`` first met in folder ``name`` (``info``: its models_info entry)."""
        return name

    def _scene_of(self, name: str, obj_id: int) -> int:
        """The BOP scene id of folder ``name`` (pppkit's layout: the object's id)."""
        return obj_id

    def _instance_box(
        self,
        folder: Path,
        info: Mapping[str, Any],
        obj_id: int,
        im_id: int,
        preds: Mapping[int, np.ndarray],
        opts: _IndexOptions,
    ) -> Any:
        """The ROI box of one instance: its GT visible box, a BOP detection or its ``pred_bbox.json`` entry."""
        if opts.bop_dets is not None:
            scene_id = self._scene_of(str(folder.relative_to(self.root)), obj_id)
            box = best_detection(opts.bop_dets, scene_id, im_id, obj_id)
            if box is None:
                raise ValueError(
                    f"{opts.detections}: no detection of object {obj_id} in scene {scene_id}, image {im_id}"
                )
            return box
        if self.bbox == "pred":
            if im_id not in preds:
                raise ValueError(f"{folder / 'pred_bbox.json'}: no detection for image id {im_id}")
            return preds[im_id]
        return info["bbox_visib" if "bbox_visib" in info else "bbox_obj"]

    def _split_ids(self, split: str | Mapping[str, Sequence[int]]) -> dict[str, list[int]] | None:
        """Image ids per object name of ``split`` (``None``: every frame)."""
        if isinstance(split, Mapping):
            return {str(name): [int(i) for i in ids] for name, ids in split.items()}
        if split not in ("train", "val", "test", "all"):
            raise ValueError(
                f"split must be 'train', 'val', 'test', 'all' or a mapping object name -> image ids, got {split!r}"
            )
        if split == "all":
            return None
        data = load_split(self.root)
        if split not in data:
            raise ValueError(
                f"{self.root / 'split.json'}: no 'val' split (real data, or written before validation splits): "
                "pass split=with_validation(load_split(root), val_fraction)['val'], or use PolarDataModule"
            )
        return data[split]

    def __len__(self) -> int:
        return len(self.frames)

    def load_frame(self, index: int) -> dict[str, Any]:
        """Full-image arrays of frame ``index``: quad (4, 3, H, W) float32 in [0, 1], mask_visib, normals, nocs."""
        return decode_frame(self._read_raw(index))

    def _read_raw(self, index: int) -> dict[str, np.ndarray]:
        fr = self.frames[index]
        return read_frame(fr["folder"], fr["im_id"], fr["index"])

    def _load_window(self, index: int) -> dict[str, np.ndarray]:
        """Stored pixels of frame ``index`` inside its :func:`roi_window` (clipped to the image), from the cache or the disk.

        Besides the arrays of :func:`~pppkit.data.reader.read_frame`: ``origin`` (x, y) of the window and the full ``image_size`` (H, W).
        """
        fr = self.frames[index]
        window = self._window(fr["bbox"])
        key = (str(fr["folder"]), fr["im_id"], fr["index"], window)
        cached = self.cache.get(key)
        if cached is not None:
            return cached
        raw = self._read_raw(index)
        H, W = raw["mask"].shape
        x0, y0, x1, y1 = clip_window(window, H, W)
        out = {
            "quad": np.ascontiguousarray(raw["quad"][:, y0:y1, x0:x1]),
            **{k: np.ascontiguousarray(raw[k][y0:y1, x0:x1]) for k in ("mask", "normals", "nocs")},
            "origin": np.array([x0, y0]),
            "image_size": np.array([H, W]),
        }
        self.cache.put(key, out)
        return out

    def _item(self, index: int, epoch: int | None) -> dict[str, Tensor]:
        fr = self.frames[index]
        window = self._load_window(index)
        data = decode_frame(window)
        return self._sample(
            _as_tensor(data["quad"]),
            torch.from_numpy(data["mask_visib"]),
            _as_tensor(data["normals"]),
            _as_tensor(data["nocs"]),
            _as_tensor(fr["R"], torch.float64),
            _as_tensor(fr["t"], torch.float64),
            _as_tensor(fr["K"], torch.float64),
            _as_tensor(fr["bbox"]),
            self.metas[fr["obj_id"]],
            index=index,
            scene_id=fr["scene_id"],
            im_id=fr["im_id"],
            epoch=epoch,
            origin=(int(window["origin"][0]), int(window["origin"][1])),
            image_size=(int(window["image_size"][0]), int(window["image_size"][1])),
        )


class SimulatedPolarDataset(_RoiDataset):
    """ROI samples rendered on the fly (nothing on disk): frame ``i`` uses seed ``(seed, obj_id, i)``.

    Args:
        objects: zoo names / :class:`ObjectModel` / mesh config mappings (default: all six);
            index ``i`` renders object ``objects[i % len(objects)]``.
        length: number of samples.
        seed: seed of the scenes (and augmentation).
        camera: :class:`Camera` (default: the paper's 612x512; use ``DEFAULT_CAMERA.scaled(0.5)`` to go faster).
        config: :class:`SceneConfig` or mapping.
        in_size / out_size / padding / train / zoom_scale / zoom_shift / bbox_jitter: ROI options.
        augment: photometric augmentation of training samples (``train``): a
            :class:`~pppkit.data.augment.PhotometricAugment`, its config mapping, or ``None``.
        num_points: model points per object.
        sym_max_step: continuous symmetry discretisation.
        targets: ``"coverage"`` or ``"nearest"`` output-grid targets (:class:`~pppkit.geometry.RoiConfig`).

    Example:
        >>> from pppkit.sim import DEFAULT_CAMERA
        >>> ds = SimulatedPolarDataset(["cup"], length=2, camera=DEFAULT_CAMERA.scaled(0.25), in_size=32, out_size=8)
        >>> s = ds[0]
        >>> s["quad"].shape, s["nocs"].shape, s["sym_R"].shape
        (torch.Size([4, 3, 32, 32]), torch.Size([3, 8, 8]), torch.Size([1, 3, 3]))
    """

    def __init__(
        self,
        objects: Sequence[str | ObjectModel | Mapping[str, Any]] | str | None = None,
        length: int = 1000,
        seed: int = 0,
        *,
        camera: Camera | Mapping[str, Any] | None = None,
        config: SceneConfig | Mapping[str, Any] | None = None,
        in_size: int = 256,
        out_size: int = 64,
        padding: float = 1.5,
        train: bool = True,
        zoom_scale: tuple[float, float] = (0.75, 1.25),
        zoom_shift: float = 0.25,
        bbox_jitter: float = 0.0,
        augment: PhotometricAugment | Mapping[str, Any] | None = None,
        num_points: int = 1000,
        sym_max_step: float = 0.01,
        targets: str = "coverage",
    ) -> None:
        super().__init__(
            in_size,
            out_size,
            padding,
            train,
            zoom_scale,
            zoom_shift,
            bbox_jitter,
            seed,
            augment=augment,
            targets=targets,
        )
        if length < 0:
            raise ValueError(f"length must be >= 0, got {length}")
        self.objects = resolve_objects(objects, num_points=num_points)
        self.length = int(length)
        self.camera = Camera.from_any(camera)
        self.config = SceneConfig.from_any(config)
        self.metas = {o.obj_id: ObjectMeta.from_object(o, sym_max_step) for o in self.objects}
        pad_object_metas(list(self.metas.values()))

    def __len__(self) -> int:
        return self.length

    def _item(self, index: int, epoch: int | None) -> dict[str, Tensor]:
        obj = self.objects[index % len(self.objects)]
        frame = render_frame(
            obj,
            seed=(self.seed, obj.obj_id, index),
            camera=self.camera,
            config=self.config,
        )
        bbox = (
            frame.bbox_visib
            if frame.px_count_visib > 0
            else np.array([self.camera.width / 2 - 8, self.camera.height / 2 - 8, 16, 16])
        )
        return self._sample(
            _as_tensor(frame.quad),
            torch.from_numpy(frame.mask_visib),
            _as_tensor(frame.normals),
            _as_tensor(frame.nocs),
            _as_tensor(frame.R, torch.float64),
            _as_tensor(frame.t, torch.float64),
            _as_tensor(frame.K, torch.float64),
            _as_tensor(bbox.astype(np.float64)),
            self.metas[obj.obj_id],
            index=index,
            scene_id=obj.obj_id,
            im_id=index,
            epoch=epoch,
        )
