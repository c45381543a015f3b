"""Plain-Python inference: checkpoint + polarisation image + K + boxes + object ids → 6D poses.

No Lightning or Hydra in the user's code: the :class:`Predictor` loads a ``pppkit-train``
checkpoint with ``torch.load(weights_only=True)``, crops the ROIs exactly as the test-time data
pipeline does (:func:`~pppkit.geometry.bbox_to_roi`, :func:`~pppkit.geometry.crop_roi`,
:func:`~pppkit.geometry.roi_intrinsics`, :func:`~pppkit.geometry.coordinate_map`) and runs the
same :func:`~pppkit.inference.rois.predict_rois` as evaluation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np
import torch
from torch import Tensor

from pppkit.geometry import RoiConfig, clip_window, coordinate_map, crop_roi, roi_intrinsics
from pppkit.inference.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.inference.rois import METHODS, RoiPrediction, predict_rois
from pppkit.models import PoseModel
from pppkit.polar import PolarPriors, demosaic, saturated_pixels, sensor_counts, view_directions

__all__ = ["Predictor", "RawImageOptions", "image_to_quad"]


class RawImageOptions(TypedDict, total=False):
    """How to read a raw image: the keyword arguments of :func:`image_to_quad` after ``image``."""

    pattern: str | None
    scale: float | None
    bits: int | None
    align: str


def image_to_quad(
    image: Tensor | np.ndarray,
    pattern: str | None = None,
    *,
    scale: float | None = None,
    bits: int | None = None,
    align: str = "low",
) -> Tensor:
    """A polarisation image in any of the usual forms → linear quadruplet :math:`(4, C, H, W)` float32.

    Args:
        image: a quadruplet :math:`(4, C, H, W)` (angles 0, 45, 90, 135°; float or integer), or a raw
            sensor mosaic :math:`(H, W)` (then ``pattern`` is required).
        pattern: ``"mono"`` or ``"rgb"`` for a raw mosaic (:func:`pppkit.polar.demosaic`); None for a quadruplet.
        scale: multiply the values by this. Default: integer input is divided by its full scale,
            2**bits − 1 (uint8 → /255, uint16 → /65535 when ``bits`` is None) — the same
            normalisation as the dataset reader; float input is taken as is.
        bits: significant bits per sample of integer input (e.g. 12 for a 12-bit sensor in uint16).
        align: ``"low"`` or ``"high"``: where the ``bits`` sit in the 16-bit (uint8: 8-bit) word
            (see :func:`pppkit.polar.sensor_counts`).

    Returns:
        :math:`(4, C, H, W)` float32, linear, ≥ 0.

    Example:
        >>> image_to_quad(np.full((4, 3, 2, 2), 255, dtype=np.uint8)).max().item()
        1.0
        >>> image_to_quad(torch.full((4, 1, 2, 2), 4095 << 4, dtype=torch.int32), bits=12, align="high").max().item()
        1.0
    """
    x = torch.as_tensor(np.ascontiguousarray(image)) if isinstance(image, np.ndarray) else image
    if not isinstance(x, Tensor):
        raise TypeError(f"image must be a Tensor or ndarray, got {type(image).__name__}")
    if x.is_floating_point():
        if bits is not None or align != "low":
            raise TypeError(
                f"bits and align describe integer images, got {x.dtype} with bits={bits!r}, align={align!r}"
            )
        default_scale = 1.0
    else:
        default_scale = 1.0 / (2**bits - 1 if bits is not None else float(torch.iinfo(x.dtype).max))
    if pattern is not None:
        if x.ndim != 2:
            raise ValueError(f"image: a raw mosaic must be (H, W), got {tuple(x.shape)}")
        x = demosaic(x[None], pattern, bits=bits, align=align)[0]
    elif x.ndim != 4 or x.shape[0] != 4:
        raise ValueError(
            f"image: expected a quadruplet (4, C, H, W) or a raw (H, W) with pattern=, got {tuple(x.shape)}"
        )
    elif not x.is_floating_point():
        x = sensor_counts(x, bits, align)
    return x.float() * (default_scale if scale is None else float(scale))


def _as_boxes(boxes: Any) -> Tensor:
    """``(N, 4)`` float32 xywh boxes from any array-like of boxes."""
    return torch.as_tensor(np.asarray(boxes, dtype=np.float32)).reshape(-1, 4)


def _check_boxes(boxes: Tensor, height: int, width: int) -> None:
    """Raise ``ValueError`` naming the first box ``(x, y, w, h)`` that is not finite, has no area or lies outside the image."""
    for i, box in enumerate(boxes.tolist()):
        x, y, w, h = box
        if not all(np.isfinite(box)) or w <= 0 or h <= 0:
            raise ValueError(f"boxes[{i}] = {box} (x, y, w, h): not a box (non-finite, or no width or height)")
        if x >= width or y >= height or x + w <= 0 or y + h <= 0:
            raise ValueError(f"boxes[{i}] = {box} (x, y, w, h) lies entirely outside the {width}x{height} image")


def _serving_roi(stored: Mapping[str, Any] | None, override: Mapping[str, Any] | None, net: PoseModel) -> RoiConfig:
    """The checkpoint's ROI with the caller's fields on top, its sizes checked against the model's."""
    fields = {**(stored or {"in_size": net.in_size, "out_size": net.out_size}), **dict(override or {})}
    roi = RoiConfig.from_any(fields)
    if (roi.in_size, roi.out_size) != (net.in_size, net.out_size):
        raise ValueError(
            f"roi: in_size/out_size {roi.in_size}/{roi.out_size} differ from the model's "
            f"{net.in_size}/{net.out_size}; they are the model's, not a serving choice"
        )
    return roi


class Predictor:
    """Load a ``pppkit-train`` checkpoint of any pose model and estimate poses of given objects in given boxes.

    The ROIs are cut with the geometry the model was trained with (the checkpoint's
    :class:`~pppkit.geometry.RoiConfig`), exactly as the test-time data pipeline cuts them.

    Args:
        checkpoint: path to a ``.ckpt`` from ``pppkit-train`` (or a dict from :func:`~pppkit.inference.checkpoint.load_checkpoint`).
        device: where to run (``"cpu"``, ``"cuda"``).
        trust: modules the checkpoint's model config may name besides pppkit (a user's own model,
            e.g. ``["mypkg"]``; see :func:`~pppkit.inference.net_from_checkpoint`).
        model: the model to load the weights into, for a checkpoint of a model built in Python.
        objects: per-object facts, overriding / extending the checkpoint's: a sequence of dicts (or a
            dict obj_id → dict) with ``obj_id``, ``eta`` (refractive index for the priors) and
            ``extents`` (3 floats, metres); ``name`` optional.
        methods: solvers to run, ``"patch"`` and/or ``"ransac"``; None: every solver the model supports.
        ransac: keyword arguments of :func:`pppkit.pnp.dense_ransac_pnp` (default: the checkpoint's).
        roi: :class:`~pppkit.geometry.RoiConfig` fields that override the checkpoint's (e.g.
            ``{"padding": 1.25}`` for detections with another margin); ``in_size`` and ``out_size``
            must stay the model's. None: the checkpoint's ROI, as training and evaluation cut it.

    Example (with a trained checkpoint)::

        predictor = Predictor("outputs/train/<run>/checkpoints/best.ckpt")
        pred = predictor(quad, K, boxes=[[210, 140, 90, 120]], obj_ids=[1])   # quad (4, 3, H, W)
        R, t = pred.poses["patch"].R, pred.poses["patch"].t                    # (N, 3, 3), (N, 3) metres
    """

    def __init__(
        self,
        checkpoint: str | Path | Mapping[str, Any],
        device: str | torch.device = "cpu",
        *,
        objects: Sequence[Mapping[str, Any]] | Mapping[int, Mapping[str, Any]] | None = None,
        methods: Sequence[str] | None = None,
        ransac: Mapping[str, Any] | None = None,
        roi: Mapping[str, Any] | None = None,
        trust: Sequence[str] = (),
        model: PoseModel | None = None,
    ) -> None:
        ckpt = checkpoint if isinstance(checkpoint, Mapping) else load_checkpoint(checkpoint)
        hp = ckpt["hyper_parameters"]
        self.device = torch.device(device)
        source = "checkpoint" if isinstance(checkpoint, Mapping) else str(checkpoint)
        self.net = net_from_checkpoint(ckpt, trust, model=model, source=source).to(self.device)
        self.in_size, self.out_size = self.net.in_size, self.net.out_size
        self.methods = tuple(METHODS if self.net.predicts_pose else ("ransac",)) if methods is None else tuple(methods)
        if "patch" in self.methods and not self.net.predicts_pose:
            raise ValueError(f"methods: 'patch' needs a learned PnP head, and {type(self.net).__name__} has none")
        self.ransac = dict(hp.get("pnp", {}).get("ransac", {}) if ransac is None else ransac)
        self.roi = _serving_roi(hp.get("roi"), roi, self.net)
        self.objects: dict[int, dict[str, Any]] = {int(o["obj_id"]): dict(o) for o in hp.get("objects", [])}
        extra = objects.values() if isinstance(objects, Mapping) else (objects or [])
        for o in extra:
            self.objects[int(o["obj_id"])] = {**self.objects.get(int(o["obj_id"]), {}), **dict(o)}

    def make_batch(self, quad: Tensor, K: Tensor | np.ndarray, boxes: Any, obj_ids: Any) -> dict[str, Tensor]:
        """ROI batch (the keys :func:`predict_rois` needs) from a full quadruplet image and boxes.

        Args:
            quad: :math:`(4, C, H, W)` linear quadruplet (see :func:`image_to_quad`).
            K: :math:`(3, 3)` intrinsics of the image.
            boxes: :math:`(N, 4)` boxes ``(x, y, w, h)`` in pixels (detections or GT); each must
                overlap the image and have a positive width and height.
            obj_ids: :math:`(N,)` object ids (keys of ``objects``).

        Returns:
            dict of :math:`(N, ...)` tensors on the predictor's device.

        Raises:
            ValueError: naming the argument: a box outside the image or empty, an unknown object id,
                a quadruplet of the wrong shape.
        """
        boxes_t = _as_boxes(boxes)
        ids = [int(i) for i in np.asarray(obj_ids).reshape(-1)]
        if len(ids) != boxes_t.shape[0]:
            raise ValueError(f"obj_ids: expected {boxes_t.shape[0]} ids (one per box), got {len(ids)}")
        missing = sorted(
            {
                i
                for i in ids
                if i not in self.objects or "eta" not in self.objects[i] or "extents" not in self.objects[i]
            }
        )
        if missing:
            raise ValueError(
                f"obj_ids {missing}: unknown objects (pass objects=[{{'obj_id', 'eta', 'extents'}}]); known: {sorted(self.objects)}"
            )
        if quad.ndim != 4 or quad.shape[0] != 4:
            raise ValueError(f"quad: expected (4, C, H, W), got {tuple(quad.shape)}")
        N = boxes_t.shape[0]
        _, C, H, W = quad.shape
        _check_boxes(boxes_t, H, W)
        K_t = torch.as_tensor(np.asarray(K, dtype=np.float32)).reshape(3, 3)[None].expand(N, 3, 3).contiguous()
        center, size = self.roi.square(boxes_t)  # as the test-time data pipeline (make_sample) does
        batch = {
            "quad": self._crop(quad.float().reshape(4 * C, H, W), boxes_t, center, size).reshape(
                N, 4, C, self.in_size, self.in_size
            ),
            "eta": torch.tensor([float(self.objects[i]["eta"]) for i in ids]),
            "interfaces": torch.tensor([int(self.objects[i].get("interfaces", 1)) for i in ids]),
            "extents": torch.tensor([list(map(float, self.objects[i]["extents"])) for i in ids]),
            "K": K_t,
            "K_roi": roi_intrinsics(K_t, center, size, self.in_size),
            "roi_center": center,
            "roi_size": size,
            "coords2d": coordinate_map(center, size, self.out_size, (H, W)),
            "obj_id": torch.tensor(ids),
        }
        return {k: v.to(self.device) for k, v in batch.items()}

    @torch.no_grad()
    def _crop(self, image: Tensor, boxes: Tensor, center: Tensor, size: Tensor) -> Tensor:
        """ROIs cropped from each box's :func:`~pppkit.geometry.roi_window`, as the datasets crop them.

        Sampling from the same window as :class:`~pppkit.data.PolarPoseDataset` (which caches only
        that window of a frame) keeps the Predictor's input bit-for-bit the evaluation's input.
        """
        _, H, W = image.shape
        rois = []
        for box, c, s in zip(boxes, center, size):
            x0, y0, x1, y1 = clip_window(self.roi.window(box.numpy()), H, W)
            local = c[None] - c.new_tensor((x0, y0))
            rois.append(crop_roi(image[None, :, y0:y1, x0:x1], local, s[None], self.in_size)[0])
        return torch.stack(rois)

    def __call__(
        self,
        image: Tensor | np.ndarray,
        K: Tensor | np.ndarray,
        boxes: Any,
        obj_ids: Any,
        **image_options: Unpack[RawImageOptions],
    ) -> RoiPrediction:
        """Estimate the pose of each (box, object id).

        Args:
            image: quadruplet :math:`(4, C, H, W)` or raw mosaic :math:`(H, W)` (with ``pattern``).
            K: :math:`(3, 3)` intrinsics.
            boxes: :math:`(N, 4)` ``(x, y, w, h)``.
            obj_ids: :math:`(N,)`.
            image_options: how to read ``image`` (:class:`RawImageOptions`, as :func:`image_to_quad`):
                ``pattern="mono"`` / ``"rgb"`` for a raw mosaic, ``scale``, and the sample depth of
                integer input with where it sits in the 16-bit word (e.g. ``bits=12, align="high"``).

        Returns:
            :class:`~pppkit.inference.rois.RoiPrediction`: ``poses[method]`` is a
            :class:`~pppkit.pnp.PoseResult` (R, t in metres, camera frame; success; ...), ``output``
            the dense maps (mask logits, normals, NOCS) per ROI, ``time_ms`` per stage.
        """
        quad = image_to_quad(image, **image_options)
        return predict_rois(self.net, self.make_batch(quad, K, boxes, obj_ids), self.methods, self.ransac)

    predict = __call__

    @torch.no_grad()
    def refractive_index_inputs(
        self,
        image: Tensor | np.ndarray,
        K: Tensor | np.ndarray,
        boxes: Any,
        obj_ids: Any,
        albedo: Tensor | np.ndarray | None = None,
        **image_options: Unpack[RawImageOptions],
    ) -> dict[str, Tensor]:
        """The inputs of :func:`~pppkit.polar.estimate_refractive_index` per ROI, on the network's output grid.

        The first pass of an explicit two-pass η estimate (see docs/polarisation.md): the network's
        normals and mask (logit > 0, less the cells that sample a saturated image pixel) at the
        objects' current ``eta``, the DOLP, AOLP and luminance intensity of the ROI quadruplet
        averaged down to the output grid (averaging the images averages the Stokes vectors, which
        are linear), and the viewing rays of the output grid. Fit with
        ``estimate_refractive_index(**inputs, kind="mixed")`` (dielectrics, textured ones with
        ``albedo=``; the single-path kinds, diffuse, specular and transmitted, take every input but
        ``intensity`` and ``albedo``), optionally pooled over frames with ``groups``; set
        ``predictor.objects[obj_id]["eta"]`` to a determined fit and predict again.

        Args:
            image, K, boxes, obj_ids, image_options: as :meth:`__call__`.
            albedo: :math:`(C, H, W)` or :math:`(H, W)` albedo map of the image (a textured object's
                model rendered at its pose; colour maps are reduced to luminance), returned on the
                output grid as ``albedo`` for the mixed model; None = not returned.

        Returns:
            dict with ``dolp``, ``aolp``, ``intensity`` (and ``albedo``) :math:`(N, 1, s, s)`,
            ``normals``, ``view_dirs`` :math:`(N, 3, s, s)` and ``mask`` :math:`(N, 1, s, s)` bool,
            ``s`` the output size.
        """
        full = image_to_quad(image, **image_options)
        batch = self.make_batch(full, K, boxes, obj_ids)
        out = predict_rois(self.net, batch, (), self.ransac).output
        quad, s = batch["quad"], self.out_size
        pooled = torch.nn.functional.adaptive_avg_pool2d(quad.flatten(1, 2), s).view(*quad.shape[:3], s, s)
        priors = PolarPriors(compile=False)
        window = (_as_boxes(boxes), batch["roi_center"].cpu(), batch["roi_size"].cpu())
        # an output cell that samples a clipped image pixel has a wrong pooled Stokes vector
        sat = self._crop(saturated_pixels(full.float()[None])[0].float(), *window)
        clipped = torch.nn.functional.adaptive_max_pool2d(sat, s).to(self.device) > 0
        extra = (
            {} if albedo is None else {"albedo": self._albedo_on_grid(albedo, window, priors, tuple(full.shape[-2:]))}
        )
        pol = priors(pooled, batch["eta"])
        rays = view_directions(roi_intrinsics(batch["K"], batch["roi_center"], batch["roi_size"], s), s, s)
        return {
            "dolp": pol.dolp,
            "aolp": pol.aolp,
            "intensity": priors.luminance(pol.intensity),
            "normals": out.normals,
            "view_dirs": rays,
            "mask": (out.mask_logits > 0) & ~clipped,
        } | extra

    def _albedo_on_grid(
        self, albedo: Tensor | np.ndarray, window: tuple[Tensor, ...], priors: PolarPriors, size: tuple[int, int]
    ) -> Tensor:
        """``(N, 1, s, s)`` luminance of an ``(C, H, W)`` / ``(H, W)`` albedo map, cropped like the ROIs and averaged to the output grid."""
        a = torch.as_tensor(np.asarray(albedo, dtype=np.float32))
        a = a[None] if a.ndim == 2 else a
        if a.ndim != 3 or tuple(a.shape[1:]) != size:
            raise ValueError(
                f"albedo: expected (C, {size[0]}, {size[1]}) or {size} like the image, got {tuple(a.shape)}"
            )
        lum = priors.luminance(a[None])[0] if a.shape[0] > 1 else a
        return torch.nn.functional.adaptive_avg_pool2d(self._crop(lum, *window), self.out_size).to(self.device)
