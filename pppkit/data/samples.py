"""ROI samples: from one frame's arrays and its object's metadata to the sample dict the model trains on.

The keys and shapes are those of ``docs/architecture.md``; :class:`RoiConfig` holds the ROI
geometry every consumer shares (datasets, DataModule, Predictor).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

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
from pppkit.losses import pad_symmetries, symmetry_transforms
from pppkit.sim import ObjectModel

__all__ = [
    "SAMPLE_KEYS",
    "ObjectMeta",
    "RoiConfig",
    "clip_window",
    "make_sample",
    "pad_object_metas",
    "roi_window",
]

SAMPLE_KEYS = (
    "quad",
    "eta",
    "interfaces",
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
    """Per-object tensors a sample needs (points, extents, diameter, padded symmetries, eta, interfaces).

    Args:
        obj_id: BOP id; name: object name; eta: priors' refractive index.
        points: ``(P, 3)`` model points (metres); extents: ``(3,)``; diameter: metres.
        info: ``models_info`` entry in metres (``unit: "m"``) for the symmetries.
        sym_max_step: BOP discretisation step of continuous symmetries.
        interfaces: surfaces the light seen through the object crosses, for the priors' diffuse
            branch (1 = opaque, the diffuse model; 4 = a thin-walled glass vessel).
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
        interfaces: int = 1,
    ) -> None:
        self.obj_id, self.name, self.eta = int(obj_id), name, float(eta)
        if isinstance(interfaces, bool) or int(interfaces) != interfaces or interfaces < 1:
            raise ValueError(f"interfaces must be an int >= 1 (1 = opaque, 4 = thin-walled glass), got {interfaces!r}")
        self.interfaces = int(interfaces)
        self.points = torch.as_tensor(np.asarray(points), dtype=torch.float32)
        self.extents = torch.as_tensor(np.asarray(extents), dtype=torch.float32)
        self.diameter = float(diameter)
        info = dict(info)
        info.setdefault("unit", "m")
        self.sym_R, self.sym_t = symmetry_transforms(info, sym_max_step)
        self.symmetric = bool(info.get("symmetries_discrete") or info.get("symmetries_continuous"))

    @classmethod
    def from_object(cls, obj: ObjectModel, sym_max_step: float = 0.01) -> ObjectMeta:
        """The metadata of a zoo or mesh :class:`~pppkit.sim.ObjectModel`."""
        return cls(
            obj.obj_id,
            obj.name,
            obj.eta,
            obj.points,
            obj.extents,
            obj.diameter,
            obj.info,
            sym_max_step,
            obj.interfaces,
        )

    def summary(self) -> dict[str, Any]:
        """The facts a :class:`~pppkit.lit.Predictor` needs, as plain types.

        Example:
            >>> from pppkit.sim import get_object
            >>> ObjectMeta.from_object(get_object("can")).summary()["obj_id"]
            3
        """
        return {
            "obj_id": int(self.obj_id),
            "name": str(self.name),
            "eta": float(self.eta),
            "interfaces": int(self.interfaces),
            "extents": [float(v) for v in self.extents.tolist()],
            "diameter": float(self.diameter),
            "symmetric": bool(self.symmetric),
        }


def pad_object_metas(metas: Sequence[ObjectMeta]) -> None:
    """Pad every object's symmetry set with the identity to the dataset's common size ``M``."""
    R, t = pad_symmetries([(m.sym_R, m.sym_t) for m in metas])
    for k, m in enumerate(metas):
        m.sym_R, m.sym_t = R[k], t[k]


def _jitter_box(bbox: Tensor, jitter: float, generator: torch.Generator) -> Tensor:
    if jitter <= 0:
        return bbox
    u = torch.rand(4, generator=generator, dtype=bbox.dtype) * 2 - 1
    wh = bbox[2:].clamp_min(1.0)
    return torch.cat([bbox[:2] + u[:2] * jitter * wh, wh * (1 + u[2:] * jitter).clamp_min(0.1)])


@dataclass(frozen=True)
class RoiConfig:
    """Geometry of the ROIs cut from frames: sizes, padding, dynamic zoom-in and test-time jitter.

    One frozen value shared by the datasets, the DataModule and the
    :class:`~pppkit.lit.Predictor` (its defaults are those of ``conf/data/*.yaml``).

    Args:
        in_size: ROI input side ``S`` (paper 256).
        out_size: output map side ``s`` (paper 64).
        padding: ROI side relative to the longer box side.
        zoom_scale: range of the ROI side's scale under dynamic zoom-in (training).
        zoom_shift: largest shift of the ROI centre under zoom-in, as a fraction of the box size.
        bbox_jitter: test-time box jitter (fraction of the box size).

    Example:
        >>> RoiConfig(in_size=128, out_size=32).padding
        1.5
    """

    in_size: int = 256
    out_size: int = 64
    padding: float = 1.5
    zoom_scale: tuple[float, float] = (0.75, 1.25)
    zoom_shift: float = 0.25
    bbox_jitter: float = 0.0

    def __post_init__(self) -> None:
        if self.in_size < 1 or self.out_size < 1:
            raise ValueError(f"in_size and out_size must be >= 1, got {self.in_size}, {self.out_size}")
        object.__setattr__(self, "in_size", int(self.in_size))
        object.__setattr__(self, "out_size", int(self.out_size))
        object.__setattr__(self, "padding", float(self.padding))
        object.__setattr__(self, "zoom_scale", tuple(float(z) for z in self.zoom_scale))
        object.__setattr__(self, "zoom_shift", float(self.zoom_shift))
        object.__setattr__(self, "bbox_jitter", float(self.bbox_jitter))

    def square(
        self, boxes: Tensor, *, zoom_in: bool = False, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """Square ROIs of ``(N, 4)`` xywh boxes: centres ``(N, 2)`` and sides ``(N,)`` (at least 2 pixels).

        Zoom-in (training) draws the ROI with :func:`~pppkit.geometry.dynamic_zoom_in`; otherwise
        the box, jittered when ``bbox_jitter > 0``, is padded with
        :func:`~pppkit.geometry.bbox_to_roi`.

        Example:
            >>> RoiConfig().square(torch.tensor([[100.0, 50.0, 20.0, 10.0]]))
            (tensor([[110.,  55.]]), tensor([30.]))
        """
        boxes = boxes.to(torch.float32)
        if zoom_in:
            center, size = dynamic_zoom_in(boxes, self.padding, self.zoom_scale, self.zoom_shift, generator=generator)
        else:
            if self.bbox_jitter > 0:
                boxes = torch.stack([_jitter_box(b, self.bbox_jitter, generator) for b in boxes])
            center, size = bbox_to_roi(boxes, self.padding)
        return center, size.clamp_min(2.0)

    def window(self, bbox: np.ndarray | Sequence[float], *, zoom_in: bool = False) -> tuple[int, int, int, int]:
        """:func:`roi_window` of ``bbox`` under this geometry (zoom-in for training, else jitter)."""
        return roi_window(bbox, self, zoom_in=zoom_in)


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
    roi: RoiConfig | None = None,
    zoom_in: bool = False,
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
        roi: the ROI geometry (:class:`RoiConfig`; default ``RoiConfig()``, the paper's 256 → 64).
        zoom_in: dynamic zoom-in (training, ``roi.zoom_scale`` and ``roi.zoom_shift``); otherwise
            the box is jittered by ``roi.bbox_jitter``.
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
    roi = RoiConfig() if roi is None else roi
    in_size, out_size = roi.in_size, roi.out_size
    center, size = roi.square(bbox[None], zoom_in=zoom_in, generator=generator)
    K64 = K.to(torch.float64)[None]
    Kf = K.to(torch.float32)[None]
    local = center - center.new_tensor(origin)  # exact: integer offsets
    quad_roi = crop_roi(quad.reshape(1, 4 * C, h, w), local, size, in_size).reshape(4, C, in_size, in_size)
    valid = mask_visib.to(torch.float32)[None, None]
    targets = torch.cat([nocs, normals], dim=0)[None].to(torch.float32)
    crop, ok = crop_roi_masked(targets, valid, local, size, out_size)
    nocs_roi = crop[0, :3]
    normals_roi = torch.nn.functional.normalize(crop[0, 3:], dim=0) * ok[0]
    R64, t64 = R.to(torch.float64)[None], t.to(torch.float64)[None]
    site = site_encode(t64, K64, center.to(torch.float64), size.to(torch.float64), out_size)[0]
    R_allo = egocentric_to_allocentric(R64, t64)[0]
    return {
        "quad": quad_roi.contiguous(),
        "eta": torch.tensor(meta.eta, dtype=torch.float32),
        "interfaces": torch.tensor(meta.interfaces, dtype=torch.int64),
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
    bbox: np.ndarray | Sequence[float], roi: RoiConfig | None = None, *, zoom_in: bool = False
) -> tuple[int, int, int, int]:
    """Pixel window ``(x0, y0, x1, y1)`` (end exclusive, not clipped to the image) that every ROI
    :func:`make_sample` can draw for ``bbox`` with the geometry ``roi`` reads from.

    Bounds the ROI's centre and side over all draws (zoom-in: centre within ``zoom_shift · (w, h)``
    of the box centre, side up to ``padding · max(w, h) · zoom_scale[1]``; test-time jitter alike),
    then adds the bilinear taps and two pixels for float32 rounding. Cropping the frame to it
    (:class:`PolarPoseDataset` does) changes no pixel any ROI reads.

    Args:
        bbox: ``(4,)`` xywh box in full-image pixels.
        roi: the ROI geometry (default ``RoiConfig()``); zoom_in: as :func:`make_sample`.

    Returns:
        ``(x0, y0, x1, y1)`` integers.

    Example:
        >>> roi_window([100.0, 50.0, 20.0, 10.0], RoiConfig(padding=1.5))  # ROI centre (110, 55), side 30
        (93, 38, 128, 73)
    """
    roi = RoiConfig() if roi is None else roi
    padding, zoom_scale, zoom_shift, bbox_jitter = roi.padding, roi.zoom_scale, roi.zoom_shift, roi.bbox_jitter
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


def clip_window(window: Sequence[int], height: int, width: int) -> tuple[int, int, int, int]:
    """A :func:`roi_window` clipped to an image of ``height`` x ``width`` (at least one pixel).

    Example:
        >>> clip_window((-5, 10, 40, 300), 240, 320)
        (0, 10, 40, 240)
    """
    x0, y0 = min(max(int(window[0]), 0), width - 1), min(max(int(window[1]), 0), height - 1)
    x1, y1 = max(min(int(window[2]), width), x0 + 1), max(min(int(window[3]), height), y0 + 1)
    return x0, y0, x1, y1
