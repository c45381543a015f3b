"""Datasets yielding the batch-sample dict of ``docs/architecture.md``: on-disk layout and on-the-fly.

Both datasets turn a full frame (quadruplet, visible mask, normals, NOCS, pose, K, box) into an
ROI sample with :func:`make_sample`: a square ROI around the box (dynamic zoom-in when training,
the GT or detected box with optional jitter at test), the quadruplet cropped to ``in_size``, the
targets cropped to ``out_size`` (NOCS/normals averaged over valid pixels only), the ROI's own
intrinsics, the 2D coordinate map, allocentric rotation, SITE, model points and padded symmetries.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset, get_worker_info

from pppkit.geometry import (
    bbox_to_roi,
    coordinate_map,
    crop_roi,
    crop_roi_masked,
    dynamic_zoom_in,
    egocentric_to_allocentric,
    roi_intrinsics,
    site_encode,
)
from pppkit.io import (
    best_detection,
    load_bop_detections,
    load_models_info,
    load_scene_camera,
    load_scene_gt,
    load_scene_gt_info,
)
from pppkit.losses import pad_symmetries, symmetry_transforms

from pppkit.sim import (
    OBJECT_MATERIALS,
    Camera,
    Material,
    ObjectModel,
    SceneConfig,
    object_from_mesh,
    render_frame,
    resolve_objects,
)

from .augment import PhotometricAugment
from .cache import FrameCache
from .layout import ANGLE_SUFFIXES, decode_nocs, decode_normals, load_split, read_image
from .sampling import seed_from

__all__ = [
    "SAMPLE_KEYS",
    "clip_window",
    "ObjectMeta",
    "PolarPoseDataset",
    "SimulatedPolarDataset",
    "make_sample",
    "roi_window",
]

SAMPLE_KEYS = (
    "quad",
    "eta",
    "K",
    "K_roi",
    "roi_center",
    "roi_size",
    "coords2d",
    "mask",
    "nocs",
    "normals",
    "R",
    "t",
    "R_allo",
    "site",
    "points",
    "extents",
    "diameter",
    "sym_R",
    "sym_t",
    "symmetric",
    "obj_id",
    "scene_id",
    "im_id",
)


class ObjectMeta:
    """Per-object tensors a sample needs (points, extents, diameter, padded symmetries, eta).

    Args:
        obj_id: BOP id; name: object name; eta: priors' refractive index.
        points: ``(P, 3)`` model points (metres); extents: ``(3,)``; diameter: metres.
        info: ``models_info`` entry in metres (``unit: "m"``) for the symmetries.
        sym_max_step: BOP discretisation step of continuous symmetries.
    """

    def __init__(
        self,
        obj_id: int,
        name: str,
        eta: float,
        points: np.ndarray,
        extents: np.ndarray,
        diameter: float,
        info: Mapping[str, Any],
        sym_max_step: float = 0.01,
    ) -> None:
        self.obj_id, self.name, self.eta = int(obj_id), name, float(eta)
        self.points = torch.as_tensor(np.asarray(points), dtype=torch.float32)
        self.extents = torch.as_tensor(np.asarray(extents), dtype=torch.float32)
        self.diameter = float(diameter)
        info = dict(info)
        info.setdefault("unit", "m")
        self.sym_R, self.sym_t = symmetry_transforms(info, sym_max_step)
        self.symmetric = bool(
            info.get("symmetries_discrete") or info.get("symmetries_continuous")
        )

    @classmethod
    def from_object(cls, obj: ObjectModel, sym_max_step: float = 0.01) -> ObjectMeta:
        return cls(
            obj.obj_id,
            obj.name,
            obj.eta,
            obj.points,
            obj.extents,
            obj.diameter,
            obj.info,
            sym_max_step,
        )


def _pad_all(metas: Sequence[ObjectMeta]) -> None:
    """Pad every object's symmetry set with the identity to the dataset's common size ``M``."""
    R, t = pad_symmetries([(m.sym_R, m.sym_t) for m in metas])
    for k, m in enumerate(metas):
        m.sym_R, m.sym_t = R[k], t[k]


def _jitter_box(bbox: Tensor, jitter: float, generator: torch.Generator) -> Tensor:
    if jitter <= 0:
        return bbox
    u = torch.rand(4, generator=generator, dtype=bbox.dtype) * 2 - 1
    wh = bbox[2:].clamp_min(1.0)
    return torch.cat(
        [bbox[:2] + u[:2] * jitter * wh, wh * (1 + u[2:] * jitter).clamp_min(0.1)]
    )


def make_sample(
    quad: Tensor,
    mask_visib: Tensor,
    normals: Tensor,
    nocs: Tensor,
    R: Tensor,
    t: Tensor,
    K: Tensor,
    bbox: Tensor,
    meta: ObjectMeta,
    *,
    in_size: int = 256,
    out_size: int = 64,
    padding: float = 1.5,
    zoom_in: bool = False,
    zoom_scale: tuple[float, float] = (0.75, 1.25),
    zoom_shift: float = 0.25,
    bbox_jitter: float = 0.0,
    generator: torch.Generator | None = None,
    scene_id: int = 0,
    im_id: int = 0,
    origin: tuple[int, int] = (0, 0),
    image_size: tuple[int, int] | None = None,
) -> dict[str, Tensor]:
    """Build one ROI training/test sample (keys of ``docs/architecture.md``, without the batch dim).

    The image arrays may be the full frame or a window of it (``origin``, ``image_size``): a window
    holding every pixel the ROI reads (:func:`roi_window`) gives the sample of the full frame up to
    float32 rounding of the sampling positions (``grid_sample`` normalises by the array's size).

    Args:
        quad: ``(4, C, H, W)`` float32 linear quadruplet (``H, W``: the full frame or the window).
        mask_visib: ``(H, W)`` bool visible mask.
        normals: ``(3, H, W)`` camera-frame normals; nocs: ``(3, H, W)`` in [0, 1].
        R, t: GT pose ``(3, 3)``, ``(3,)`` metres; K: ``(3, 3)``.
        bbox: ``(4,)`` xywh box for the ROI (GT visible box or a detection).
        meta: the object's :class:`ObjectMeta`.
        in_size / out_size: ROI input side and output map side.
        padding: ROI side relative to the longer box side.
        zoom_in: dynamic zoom-in (training) with ``zoom_scale`` and ``zoom_shift``.
        bbox_jitter: test-time box jitter (fraction of the box size).
        generator: randomness for zoom-in / jitter.
        scene_id / im_id: identifiers.
        origin: full-image pixel ``(x, y)`` of the arrays' top-left pixel (``(0, 0)``: the full frame).
        image_size: full-image ``(height, width)`` (default: the arrays' size).

    Returns:
        dict of tensors: ``quad (4, C, S, S)``, ``eta ()``, ``K``, ``K_roi (3, 3)``, ``roi_center (2,)``,
        ``roi_size ()``, ``coords2d (2, s, s)``, ``mask (1, s, s)``, ``nocs``/``normals (3, s, s)``,
        ``R``, ``t``, ``R_allo``, ``site (3,)``, ``points (P, 3)``, ``extents (3,)``, ``diameter ()``,
        ``sym_R (M, 3, 3)``, ``sym_t (M, 3)``, ``symmetric ()`` bool, ``obj_id``/``scene_id``/``im_id ()`` int64.
    """
    if quad.ndim != 4 or quad.shape[0] != 4:
        raise ValueError(f"quad must be (4, C, H, W), got {tuple(quad.shape)}")
    _, C, h, w = quad.shape
    H, W = (h, w) if image_size is None else (int(image_size[0]), int(image_size[1]))
    generator = generator if generator is not None else torch.Generator().manual_seed(0)
    box = bbox.to(torch.float32)
    if zoom_in:
        center, size = dynamic_zoom_in(
            box[None], padding, zoom_scale, zoom_shift, generator=generator
        )
    else:
        center, size = bbox_to_roi(
            _jitter_box(box, bbox_jitter, generator)[None], padding
        )
    size = size.clamp_min(2.0)
    K64 = K.to(torch.float64)[None]
    Kf = K.to(torch.float32)[None]
    local = center - center.new_tensor(origin)  # exact: integer offsets
    quad_roi = crop_roi(quad.reshape(1, 4 * C, h, w), local, size, in_size).reshape(
        4, C, in_size, in_size
    )
    valid = mask_visib.to(torch.float32)[None, None]
    targets = torch.cat([nocs, normals], dim=0)[None].to(torch.float32)
    crop, ok = crop_roi_masked(targets, valid, local, size, out_size)
    nocs_roi = crop[0, :3]
    normals_roi = torch.nn.functional.normalize(crop[0, 3:], dim=0) * ok[0]
    R64, t64 = R.to(torch.float64)[None], t.to(torch.float64)[None]
    site = site_encode(
        t64, K64, center.to(torch.float64), size.to(torch.float64), out_size
    )[0]
    R_allo = egocentric_to_allocentric(R64, t64)[0]
    return {
        "quad": quad_roi.contiguous(),
        "eta": torch.tensor(meta.eta, dtype=torch.float32),
        "K": Kf[0],
        "K_roi": roi_intrinsics(Kf, center, size, in_size)[0],
        "roi_center": center[0],
        "roi_size": size[0],
        "coords2d": coordinate_map(center, size, out_size, (H, W))[0],
        "mask": ok[0],
        "nocs": nocs_roi,
        "normals": normals_roi,
        "R": R64[0].to(torch.float32),
        "t": t64[0].to(torch.float32),
        "R_allo": R_allo.to(torch.float32),
        "site": site.to(torch.float32),
        "points": meta.points,
        "extents": meta.extents,
        "diameter": torch.tensor(meta.diameter, dtype=torch.float32),
        "sym_R": meta.sym_R,
        "sym_t": meta.sym_t,
        "symmetric": torch.tensor(meta.symmetric),
        "obj_id": torch.tensor(meta.obj_id, dtype=torch.int64),
        "scene_id": torch.tensor(scene_id, dtype=torch.int64),
        "im_id": torch.tensor(im_id, dtype=torch.int64),
    }


def roi_window(
    bbox: np.ndarray | Sequence[float],
    *,
    padding: float = 1.5,
    zoom_in: bool = False,
    zoom_scale: tuple[float, float] = (0.75, 1.25),
    zoom_shift: float = 0.25,
    bbox_jitter: float = 0.0,
) -> tuple[int, int, int, int]:
    """Pixel window ``(x0, y0, x1, y1)`` (end exclusive, not clipped to the image) that every ROI
    :func:`make_sample` can draw for ``bbox`` with these options reads from.

    Bounds the ROI's centre and side over all draws (zoom-in: centre within ``zoom_shift · (w, h)``
    of the box centre, side up to ``padding · max(w, h) · zoom_scale[1]``; test-time jitter alike),
    then adds the bilinear taps and two pixels for float32 rounding. Cropping the frame to it
    (:class:`PolarPoseDataset` does) changes no pixel any ROI reads.

    Args:
        bbox: ``(4,)`` xywh box in full-image pixels.
        padding / zoom_in / zoom_scale / zoom_shift / bbox_jitter: the options of :func:`make_sample`.

    Returns:
        ``(x0, y0, x1, y1)`` integers.

    Example:
        >>> roi_window([100.0, 50.0, 20.0, 10.0], padding=1.5)  # ROI centre (110, 55), side 30
        (93, 38, 128, 73)
    """
    x, y, w, h = (float(v) for v in np.asarray(bbox, dtype=np.float64).reshape(4))
    if zoom_in:
        dev = np.array([zoom_shift * w, zoom_shift * h])
        side = padding * max(w, h) * float(zoom_scale[1])
    elif bbox_jitter > 0:
        wh = np.maximum([w, h], 1.0)  # the jitter's clamp
        dev = 2.0 * bbox_jitter * wh + 1.0
        side = padding * float(wh.max()) * (1.0 + bbox_jitter)
    else:
        dev = np.zeros(2)
        side = padding * max(w, h)
    reach = dev + 0.5 * max(side, 2.0)  # make_sample's clamp of the side
    center = np.array([x + 0.5 * w, y + 0.5 * h])
    low = np.floor(center - reach).astype(int) - 2
    high = np.ceil(center + reach).astype(int) + 3
    return int(low[0]), int(low[1]), int(high[0]), int(high[1])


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
    ) -> None:
        if in_size < 1 or out_size < 1:
            raise ValueError(
                f"in_size and out_size must be >= 1, got {in_size}, {out_size}"
            )
        self.in_size, self.out_size, self.padding = (
            int(in_size),
            int(out_size),
            float(padding),
        )
        self.train, self.zoom_scale, self.zoom_shift = (
            bool(train),
            tuple(zoom_scale),
            float(zoom_shift),
        )
        self.bbox_jitter, self.seed = float(bbox_jitter), int(seed)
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
            in_size=self.in_size,
            out_size=self.out_size,
            padding=self.padding,
            zoom_in=self.train,
            zoom_scale=self.zoom_scale,
            zoom_shift=self.zoom_shift,
            bbox_jitter=0.0 if self.train else self.bbox_jitter,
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
        """:func:`roi_window` of ``bbox`` with this dataset's ROI options."""
        return roi_window(
            bbox,
            padding=self.padding,
            zoom_in=self.train,
            zoom_scale=self.zoom_scale,
            zoom_shift=self.zoom_shift,
            bbox_jitter=0.0 if self.train else self.bbox_jitter,
        )


def clip_window(window: Sequence[int], height: int, width: int) -> tuple[int, int, int, int]:
    """A :func:`roi_window` clipped to an image of ``height`` x ``width`` (at least one pixel).

    Example:
        >>> clip_window((-5, 10, 40, 300), 240, 320)
        (0, 10, 40, 240)
    """
    x0, y0 = min(max(int(window[0]), 0), width - 1), min(max(int(window[1]), 0), height - 1)
    x1, y1 = max(min(int(window[2]), width), x0 + 1), max(min(int(window[3]), height), y0 + 1)
    return x0, y0, x1, y1


def _as_tensor(a: np.ndarray, dtype: torch.dtype = torch.float32) -> Tensor:
    return torch.from_numpy(np.ascontiguousarray(a)).to(dtype)


class PolarPoseDataset(_RoiDataset):
    """ROI samples from a dataset in the PPP-Net layout (simulated by :func:`write_dataset` or real).

    Args:
        root: dataset folder (one sub-folder per object, see :mod:`pppkit.data.layout`).
        split: ``"train"``, ``"val"``, ``"test"`` (ids from ``root/split.json``; ``"val"`` only where it
            has one, see :func:`~pppkit.data.layout.with_validation`), ``"all"``, or a mapping object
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
        )
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.root}: dataset folder not found")
        if bbox not in ("gt", "pred"):
            raise ValueError(f"bbox must be 'gt' or 'pred', got {bbox!r}")
        if detections is not None and bbox != "pred":
            raise ValueError(f"detections={str(detections)!r} are test boxes: pass bbox='pred' with them (got bbox={bbox!r})")
        bop_dets = load_bop_detections(detections) if detections is not None else None
        self.split, self.bbox = split, bbox
        split_ids = self._split_ids(split)
        self.cache = cache_bytes if isinstance(cache_bytes, FrameCache) else FrameCache(cache_bytes)
        if objects is None:
            objects = (
                sorted(split_ids)
                if split_ids is not None
                else sorted(
                    p.name
                    for p in self.root.iterdir()
                    if (p / "scene_gt.json").is_file()
                )
            )
        if isinstance(objects, str):
            objects = [objects]
        if not objects:
            raise ValueError(
                f"{self.root}: no object folders (with scene_gt.json) found"
            )
        models_root = (
            Path(models_root) if models_root is not None else self.root / "models"
        )
        infos_path = models_root / "models_info.json"
        if not infos_path.is_file():
            raise FileNotFoundError(
                f"{infos_path}: models_info.json not found (needed for extents, symmetries)"
            )
        infos = load_models_info(infos_path)
        self.frames: list[dict[str, Any]] = []
        self.skipped: list[tuple[str, int, int]] = []
        self.metas: dict[int, ObjectMeta] = {}
        self._folder_of: dict[int, Path] = {}
        for name in objects:
            folder = self.root / name
            if not folder.is_dir():
                raise FileNotFoundError(f"{folder}: object folder not found")
            gt = load_scene_gt(folder / "scene_gt.json", unit=scene_gt_unit)
            info = load_scene_gt_info(folder / "scene_gt_info.json")
            cam_path = folder / "scene_camera.json"
            cams = load_scene_camera(cam_path) if cam_path.is_file() else {}
            preds = self._load_preds(folder) if bbox == "pred" and bop_dets is None else {}
            ids = sorted(gt) if split_ids is None else split_ids.get(name)
            if ids is None:
                raise ValueError(
                    f"{self.root / 'split.json'}: no {split if isinstance(split, str) else 'given'!r} ids for object {name!r}"
                )
            for im_id in ids:
                if im_id not in gt:
                    raise ValueError(
                        f"{folder / 'scene_gt.json'}: image id {im_id} (from the split) is missing"
                    )
                if im_id not in info or len(info[im_id]) != len(gt[im_id]):
                    raise ValueError(
                        f"{folder / 'scene_gt_info.json'}: image id {im_id} missing or its object count "
                        f"differs from scene_gt.json"
                    )
                for k, entry in enumerate(gt[im_id]):
                    obj_id = entry["obj_id"]
                    if obj_id not in infos:
                        raise ValueError(
                            f"{infos_path}: object id {obj_id} (from {folder / 'scene_gt.json'}) is missing"
                        )
                    if obj_id not in self.metas:
                        self.metas[obj_id] = self._meta(
                            obj_id,
                            name,
                            infos[obj_id],
                            models_root,
                            num_points,
                            etas,
                            sym_max_step,
                        )
                    box_key = (
                        "bbox_visib" if "bbox_visib" in info[im_id][k] else "bbox_obj"
                    )
                    box = info[im_id][k][box_key]
                    if bop_dets is not None:
                        # scene_id = obj_id: one object folder is one BOP scene
                        box = best_detection(bop_dets, obj_id, im_id, obj_id)
                        if box is None:
                            raise ValueError(f"{detections}: no detection of object {obj_id} in scene {obj_id}, image {im_id}")
                    elif bbox == "pred":
                        if im_id not in preds:
                            raise ValueError(
                                f"{folder / 'pred_bbox.json'}: no detection for image id {im_id}"
                            )
                        box = preds[im_id]
                    visib = float(info[im_id][k].get("visib_fract", 1.0))
                    if visib < min_visib_fract or min(box[2], box[3]) <= 0:
                        self.skipped.append((str(folder), im_id, k))
                        continue
                    if im_id in cams:
                        K = cams[im_id]["K"]
                    else:
                        K = Camera.from_any(camera).K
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
                            "scene_id": obj_id,
                        }
                    )
        if self.skipped:
            warnings.warn(
                f"{self.root}: skipped {len(self.skipped)} object instances with an empty box or visib_fract < "
                f"{min_visib_fract} (listed in .skipped)",
                stacklevel=2,
            )
        _pad_all(list(self.metas.values()))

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

    @staticmethod
    def _load_preds(folder: Path) -> dict[int, np.ndarray]:
        path = folder / "pred_bbox.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: pred_bbox.json not found (bbox='pred')")
        import json

        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: invalid JSON ({err})") from err
        out = {}
        for key, value in data.items():
            if isinstance(value, list) and value and isinstance(value[0], (dict, list)):
                cands = [
                    v if isinstance(v, dict) else {"bbox": v, "score": 1.0}
                    for v in value
                ]
                value = max(cands, key=lambda v: float(v.get("score", 1.0)))
            box = value["bbox"] if isinstance(value, dict) else value
            try:
                arr = np.asarray(box, dtype=np.float64).reshape(4)
            except (ValueError, TypeError) as err:
                raise ValueError(
                    f"{path}: image {key}: box must be 4 numbers [x, y, w, h], got {box!r}"
                ) from err
            out[int(key)] = arr
        return out

    @staticmethod
    def _meta(
        obj_id: int,
        name: str,
        info: dict[str, Any],
        models_root: Path,
        num_points: int,
        etas: Mapping[str, float] | None,
        sym_max_step: float,
    ) -> ObjectMeta:
        mesh_path = next(
            (
                models_root / f"obj_{obj_id:06d}{ext}"
                for ext in (".ply", ".obj", ".stl")
                if (models_root / f"obj_{obj_id:06d}{ext}").is_file()
            ),
            None,
        )
        if mesh_path is None:
            raise FileNotFoundError(
                f"{models_root}/obj_{obj_id:06d}.ply: model mesh not found"
            )
        name = str(info.get("name", name))
        if etas is not None and name in etas:
            eta = float(etas[name])
        elif "eta" in info:
            eta = float(info["eta"])
        elif name in OBJECT_MATERIALS:
            eta = OBJECT_MATERIALS[name].eta
        else:
            raise ValueError(
                f"{models_root / 'models_info.json'}: object {obj_id} ({name!r}) has no 'eta'; pass etas="
            )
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
        )

    def __len__(self) -> int:
        return len(self.frames)

    def _read_raw(self, index: int) -> dict[str, np.ndarray]:
        """Frame ``index`` as stored: quad ``(4, H, W, C)`` and mask ``(H, W)`` (uint8 / uint16), encoded normals / nocs ``(H, W, 3)``."""
        fr = self.frames[index]
        folder, im_id = fr["folder"], fr["im_id"]
        imgs = [
            read_image(folder / "pol" / f"{im_id:06d}_{s}.png") for s in ANGLE_SUFFIXES
        ]
        shapes = {im.shape for im in imgs}
        if len(shapes) != 1:
            raise ValueError(
                f"{folder / 'pol'}: images of frame {im_id} differ in size: {sorted(shapes)}"
            )
        quad = np.stack([im if im.ndim == 3 else im[..., None] for im in imgs])
        # one object per image in the PPP-Net layout ({im_id}.png); BOP names per-object files {im_id}_{k}.png
        name = f"{im_id:06d}_{fr['index']:06d}.png"
        if not (folder / "mask_visib" / name).is_file():
            name = f"{im_id:06d}.png"
        mask_path = folder / "mask_visib" / name
        mask = read_image(mask_path)
        if mask.ndim == 3:
            mask = mask[..., 0]
        if mask.shape != quad.shape[1:3]:
            raise ValueError(
                f"{mask_path}: size {mask.shape} differs from the polarised images {quad.shape[1:3]}"
            )
        raw = {"quad": quad, "mask": mask}
        for key, what in (("normals", "gt_normals_visib"), ("nocs", "gt_nocs_visib")):
            raw[key] = read_image(folder / what / name)
            if raw[key].shape[:2] != mask.shape:
                raise ValueError(
                    f"{folder / what / name}: size {raw[key].shape[:2]} differs from the mask {mask.shape}"
                )
        return raw

    @staticmethod
    def _decode(raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Arrays of :meth:`_read_raw` (or a window of them) -> quad ``(4, C, h, w)`` float32 in [0, 1], mask_visib, normals, nocs."""
        scale = 65535.0 if raw["quad"].dtype == np.uint16 else 255.0
        quad = raw["quad"].astype(np.float32) / scale
        return {
            "quad": quad.transpose(0, 3, 1, 2),
            "mask_visib": raw["mask"] > 0,
            "normals": decode_normals(raw["normals"]),
            "nocs": decode_nocs(raw["nocs"]),
        }

    def load_frame(self, index: int) -> dict[str, Any]:
        """Full-image arrays of frame ``index``: quad (4, 3, H, W) float32 in [0, 1], mask_visib, normals, nocs."""
        return self._decode(self._read_raw(index))

    def _load_window(self, index: int) -> dict[str, np.ndarray]:
        """Stored pixels of frame ``index`` inside its :func:`roi_window` (clipped to the image), from the cache or the disk.

        Besides the arrays of :meth:`_read_raw`: ``origin`` (x, y) of the window and the full ``image_size`` (H, W).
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
        data = self._decode(window)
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

def _frame_offset(info: Mapping[str, Any], obj: ObjectModel) -> np.ndarray:
    """Translation from the re-centred mesh frame back to the frame of ``models_info`` (0 for pppkit data)."""
    if all(f"min_{a}" in info for a in "xyz") and all(
        f"size_{a}" in info for a in "xyz"
    ):
        center = np.array(
            [info[f"min_{a}"] + 0.5 * info[f"size_{a}"] for a in "xyz"],
            dtype=np.float32,
        )
        return center
    return np.zeros(3, np.float32)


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
    ) -> None:
        super().__init__(
            in_size, out_size, padding, train, zoom_scale, zoom_shift, bbox_jitter, seed, augment=augment
        )
        if length < 0:
            raise ValueError(f"length must be >= 0, got {length}")
        self.objects = resolve_objects(objects, num_points=num_points)
        self.length = int(length)
        self.camera = Camera.from_any(camera)
        self.config = SceneConfig.from_any(config)
        self.metas = {
            o.obj_id: ObjectMeta.from_object(o, sym_max_step) for o in self.objects
        }
        _pad_all(list(self.metas.values()))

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
            else np.array(
                [self.camera.width / 2 - 8, self.camera.height / 2 - 8, 16, 16]
            )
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
