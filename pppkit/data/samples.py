"""ROI samples: from one frame's arrays and its object's metadata to the sample dict the model trains on.

The keys and shapes are those of ``docs/architecture.md``; the ROI geometry every consumer shares
is :class:`~pppkit.geometry.RoiConfig`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from pppkit.geometry import (
    coordinate_map,
    crop_roi,
    crop_roi_coverage,
    crop_roi_masked,
    egocentric_to_allocentric,
    normalize_vectors,
    pad_symmetries,
    roi_intrinsics,
    site_encode,
    symmetry_transforms,
)
from pppkit.geometry.window import RoiConfig
from pppkit.sim import ObjectModel

__all__ = [
    "SAMPLE_KEYS",
    "ObjectMeta",
    "make_sample",
    "pad_object_metas",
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
        """The facts a :class:`~pppkit.inference.Predictor` needs, as plain types.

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
        ``roi_size ()``, ``coords2d (2, s, s)``, ``mask (1, s, s)`` (the covered fraction of each cell, or {0, 1}
        with ``roi.targets="nearest"``), ``nocs``/``normals (3, s, s)``,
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
    crop_targets = crop_roi_coverage if roi.targets == "coverage" else crop_roi_masked
    crop, ok = crop_targets(targets, valid, local, size, out_size)
    nocs_roi = crop[0, :3]
    # unit normals on every covered cell (a fractional coverage must not shorten them)
    normals_roi = normalize_vectors(crop[0, 3:], dim=0) * (ok[0] > 0)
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
