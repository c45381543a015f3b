"""PoseEvaluator: per-object, per-PnP-method accumulation of pose and normal metrics (torchmetrics, DDP-safe)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from pppkit._checks import check_pose_pair, check_shape

from .bop import MSPD_THRESHOLDS, MSSD_THRESHOLDS, average_recall, mspd, mssd
from .normals import normal_angles, summarise_angles
from .pose import add_or_adds, adds_recall, projection_error, rotation_error, translation_error

__all__ = ["PoseEstimates", "PoseEvaluator", "PoseTargets"]

# Columns of one accumulated pose row (stored flattened: a rank without data contributes an empty 1-D tensor under DDP).
_COLS = ("obj_id", "success", "err", "re", "te", "diameter", "mssd", "mspd", "proj", "time_ms")
_C = {name: i for i, name in enumerate(_COLS)}
# Columns of one accumulated mask row (one ROI): cell counts of the thresholded prediction, the
# ground truth, their intersection and their union.
_MASK_COLS = ("obj_id", "pred", "gt", "intersection", "union")


def _nanmean(values: Sequence[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return sum(finite) / len(finite) if finite else math.nan


def _median(x: Tensor) -> float:
    if x.numel() == 0:
        return math.nan
    s = x.sort().values
    n = s.numel()
    return float(0.5 * (s[(n - 1) // 2] + s[n // 2]))


def _mean(x: Tensor) -> float:
    return float(x.mean()) if x.numel() else math.nan


@dataclass(frozen=True)
class PoseEstimates:
    """One method's pose estimates for a batch of ``B`` ROIs.

    Attributes:
        R: (B, 3, 3) estimates (NaN allowed where ``success`` is False).
        t: (B, 3) metres.
        success: (B,) bool; non-finite estimates are failures too.
        time_ms: (B,) run time per estimate, or None.
    """

    R: Tensor
    t: Tensor
    success: Tensor
    time_ms: Tensor | None = None

    @classmethod
    def from_result(cls, result: Any) -> PoseEstimates:
        """From any object with ``R``, ``t``, ``success`` and ``time_ms`` (e.g. :class:`~pppkit.pnp.PoseResult`)."""
        return cls(result.R, result.t, result.success, getattr(result, "time_ms", None))


@dataclass(frozen=True)
class PoseTargets:
    """Ground truth and object facts for a batch of ``B`` ROIs.

    Attributes:
        obj_id: (B,) object ids.
        R, t: (B, 3, 3), (B, 3) ground-truth pose (metres).
        points: (B, P, 3) model points, metres.
        diameter: (B,) metres.
        symmetric: (B,) bool (ADD-S instead of ADD).
        K: (B, 3, 3) intrinsics.
        sym_R, sym_t: (B, M, 3, 3), (B, M, 3) symmetries, or None (identity).
    """

    obj_id: Tensor
    R: Tensor
    t: Tensor
    points: Tensor
    diameter: Tensor
    symmetric: Tensor
    K: Tensor
    sym_R: Tensor | None = None
    sym_t: Tensor | None = None

    @classmethod
    def from_batch(cls, batch: Mapping[str, Tensor]) -> PoseTargets:
        """From a batch of the datasets (keys of ``docs/architecture.md``)."""
        return cls(
            batch["obj_id"],
            batch["R"],
            batch["t"],
            batch["points"],
            batch["diameter"],
            batch["symmetric"],
            batch["K"],
            batch.get("sym_R"),
            batch.get("sym_t"),
        )


class PoseEvaluator(Metric):
    r"""Accumulate pose errors per object and per PnP method; report recalls, errors and failures.

    Each :meth:`update` adds one batch for one method (``"patch"``, ``"ransac"``, ...). Per object
    and method :meth:`compute` gives: sample and failure counts; ADD(-S) recall at each
    ``k · diameter`` of ``thresholds`` (ADD-S for symmetric objects, failures count as misses);
    mean and median rotation error (degrees, symmetry-aware: minimum over ``sym_R``) and
    translation error (metres) over successful estimates; the 5°5cm rate; 2D projection error
    (mean, px) and its 5 px recall; BOP MSSD and MSPD average recalls (thresholds
    :data:`MSSD_THRESHOLDS` · diameter and :data:`MSPD_THRESHOLDS` · ``image_width``/640); the mean
    time. ``"mean"`` averages each figure over objects (counts are summed). Rates are fractions in
    [0, 1]. :meth:`update_normals` adds normal-error pixels and :meth:`update_masks` the mask
    head's cells (a classical solver reads its correspondences inside the predicted mask);
    :func:`pppkit.reporting.report.evaluator_markdown` formats the results as Markdown tables.

    States are lists reduced by concatenation, so under DDP every process's samples are gathered
    before :meth:`compute`; results do not depend on how the data was split into batches.

    Args:
        methods: PnP method names accepted by :meth:`update`.
        object_names: ``{obj_id: name}`` for the tables (default: the id).
        thresholds: ADD(-S) thresholds as fractions of the diameter.
        image_width: image width in pixels for the MSPD thresholds.
        bop_errors: compute MSSD/MSPD (cost ``B · M · P`` per update).
        kwargs: passed to :class:`torchmetrics.Metric`.

    Example:
        >>> ev = PoseEvaluator(methods=("patch",), object_names={1: "cup"})
        >>> R = torch.eye(3)[None].repeat(2, 1, 1); t = torch.tensor([[0.0, 0.0, 0.5]]).repeat(2, 1)
        >>> K = torch.tensor([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]).repeat(2, 1, 1)
        >>> pts = torch.rand(2, 100, 3) * 0.1 - 0.05
        >>> estimates = PoseEstimates(R, t + torch.tensor([0.002, 0, 0]), torch.tensor([True, False]))
        >>> targets = PoseTargets(torch.tensor([1, 1]), R, t, pts, torch.full((2,), 0.15), torch.tensor([False, False]), K)
        >>> ev.update("patch", estimates, targets)
        >>> res = ev.compute()["methods"]["patch"]["objects"][1]
        >>> res["n"], res["failures"], res["add_s@0.1d"]
        (2, 1, 0.5)
    """

    is_differentiable = False
    higher_is_better = None
    full_state_update = False

    def __init__(
        self,
        methods: Sequence[str] = ("patch", "ransac"),
        object_names: Mapping[int, str] | None = None,
        *,
        thresholds: Sequence[float] = (0.02, 0.05, 0.1),
        image_width: float = 640.0,
        bop_errors: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if isinstance(methods, str) or len(methods) == 0 or len(set(methods)) != len(methods):
            raise ValueError(f"methods: expected distinct method names, got {methods!r}")
        self.methods = tuple(methods)
        # Keys may arrive as strings (JSON, Hydra configs): object ids are ints everywhere else.
        self.object_names = {int(k): str(v) for k, v in (object_names or {}).items()}
        self.thresholds = tuple(float(k) for k in thresholds)
        self.image_width = float(image_width)
        self.bop_errors = bool(bop_errors)
        for method in self.methods:
            self.add_state(self._state(method), default=[], dist_reduce_fx="cat")
        self.add_state("normal_rows", default=[], dist_reduce_fx="cat")
        self.add_state("mask_rows", default=[], dist_reduce_fx="cat")

    @staticmethod
    def _state(method: str) -> str:
        return f"rows_{method}"

    def update(  # type: ignore[override]
        self,
        method: str,
        estimates: PoseEstimates | Any,
        targets: PoseTargets | Mapping[str, Tensor] | Tensor,
        *positional: Any,
        time_ms: Tensor | None = None,
    ) -> None:
        """Add a batch of estimates of one method.

        Args:
            method: one of ``methods``.
            estimates: :class:`PoseEstimates`, or a :class:`~pppkit.pnp.PoseResult`.
            targets: :class:`PoseTargets`, or a dataset batch (:meth:`PoseTargets.from_batch`).
            positional / time_ms: the older positional form ``update(method, obj_id, R_pred, t_pred,
                success, R_gt, t_gt, points, diameter, symmetric, sym_R, sym_t, K, time_ms=None)``.
        """
        if isinstance(estimates, Tensor):
            estimates, targets = _from_positional(estimates, targets, *positional, time_ms=time_ms)
        elif positional or time_ms is not None:
            raise TypeError("update(method, estimates, targets): time_ms belongs to the estimates")
        if not isinstance(estimates, PoseEstimates):
            estimates = PoseEstimates.from_result(estimates)
        if isinstance(targets, Mapping):
            targets = PoseTargets.from_batch(targets)
        self._add(method, estimates, targets)

    def _add(self, method: str, est: PoseEstimates, gt: PoseTargets) -> None:
        R_pred, t_pred, success, time_ms = est.R, est.t, est.success, est.time_ms
        obj_id, R_gt, t_gt, points, diameter = gt.obj_id, gt.R, gt.t, gt.points, gt.diameter
        symmetric, sym_R, sym_t, K = gt.symmetric, gt.sym_R, gt.sym_t, gt.K
        if method not in self.methods:
            raise ValueError(f"method: expected one of {self.methods}, got {method!r}")
        B = check_pose_pair(R_pred, t_pred, R_gt, t_gt, points)
        for name, x in (
            ("obj_id", obj_id),
            ("success", success),
            ("diameter", diameter),
            ("symmetric", symmetric),
            ("time_ms", time_ms),
        ):
            check_shape(x, name, (B,), optional=True)
        check_shape(K, "K", (B, 3, 3))
        check_shape(sym_R, "sym_R", (B, None, 3, 3), optional=True)
        ok = success.to(torch.bool) & R_pred.isfinite().all(-1).all(-1) & t_pred.isfinite().all(-1)
        rows = torch.full((B, len(_COLS)), math.nan, dtype=torch.float64, device=R_pred.device)
        rows[:, _C["obj_id"]] = obj_id.to(torch.float64)
        rows[:, _C["success"]] = ok.to(torch.float64)
        rows[:, _C["diameter"]] = diameter.to(torch.float64)
        if time_ms is not None:
            rows[:, _C["time_ms"]] = time_ms.to(torch.float64)
        idx = ok.nonzero().squeeze(1)
        if idx.numel():
            Rp, tp, Rg, tg, pts, Kk = (x[idx] for x in (R_pred, t_pred, R_gt, t_gt, points, K))
            sR = None if sym_R is None else sym_R[idx]
            st = None if sym_t is None else sym_t[idx]
            rows[idx, _C["err"]] = add_or_adds(Rp, tp, Rg, tg, pts, symmetric[idx]).to(torch.float64)
            rows[idx, _C["re"]] = rotation_error(Rp, Rg, sym_R=sR).to(torch.float64)
            rows[idx, _C["te"]] = translation_error(tp, tg).to(torch.float64)
            rows[idx, _C["proj"]] = projection_error(Rp, tp, Rg, tg, pts, Kk).to(torch.float64)
            if self.bop_errors:
                rows[idx, _C["mssd"]] = mssd(Rp, tp, Rg, tg, pts, sR, st).to(torch.float64)
                cap = max(MSPD_THRESHOLDS) * self.image_width / 640.0  # recall needs exact values only below it
                rows[idx, _C["mspd"]] = mspd(Rp, tp, Rg, tg, pts, sR, st, Kk, max_error=cap).to(torch.float64)
        getattr(self, self._state(method)).append(rows.reshape(-1).to(self.dtype))

    @torch.no_grad()
    def update_normals(self, obj_id: Tensor, pred: Tensor, gt: Tensor, mask: Tensor) -> None:
        """Add normal-error pixels: pred/gt (B, 3, H, W), mask (B, 1, H, W) (> 0.5 counts), obj_id (B,)."""
        angles_per_px = normal_angles(pred, gt, mask)
        check_shape(obj_id, "obj_id", (pred.shape[0],))
        counts = (mask[:, 0] > 0.5).flatten(1).sum(1)
        ids = obj_id.to(angles_per_px.dtype).repeat_interleave(counts.to(angles_per_px.device))
        self.normal_rows.append(torch.stack([ids, angles_per_px], 1).reshape(-1).to(self.dtype))
        # update_normals is not torchmetrics' wrapped update: invalidate the cached result by hand.
        self._update_count += 1
        self._computed = None

    def update_masks(self, obj_id: Tensor, pred: Tensor, gt: Tensor) -> None:
        """Add the mask head's result per ROI: pred/gt (B, 1, H, W) probabilities or {0, 1} (> 0.5 counts), obj_id (B,).

        Both maps are thresholded at 0.5: with coverage targets (fractional ground truth) a cell
        counts as object when more than half of it is covered, and the predicted coverage alike,
        so the IoU compares the two half-covered masks (a part thinner than half a cell is in neither).
        """
        check_shape(pred, "pred", ("B", 1, "H", "W"))
        check_shape(gt, "gt", (pred.shape[0], 1, *pred.shape[-2:]))
        check_shape(obj_id, "obj_id", (pred.shape[0],))
        p, g = (pred > 0.5).flatten(1), (gt.to(pred.device) > 0.5).flatten(1)
        counts = [x.sum(1) for x in (p, g, p & g, p | g)]
        rows = torch.stack([obj_id.to(p.device), *counts], 1).to(torch.float64)
        self.mask_rows.append(rows.reshape(-1).to(self.dtype))
        self._update_count += 1  # not torchmetrics' wrapped update either
        self._computed = None

    def _rows(self, name: str, cols: int) -> Tensor:
        state = getattr(self, name)
        if isinstance(state, list):
            state = dim_zero_cat(state) if state else torch.zeros(0, device=self.device)
        return state.to(torch.float64).reshape(-1, cols)

    def _object_name(self, obj_id: int) -> str:
        return self.object_names.get(obj_id, str(obj_id))

    def _summary(self, rows: Tensor) -> dict[str, Any]:
        ok = rows[:, _C["success"]] > 0
        err, diam = rows[:, _C["err"]], rows[:, _C["diameter"]]
        re, te = rows[:, _C["re"]], rows[:, _C["te"]]
        out: dict[str, Any] = {"n": int(rows.shape[0]), "failures": int((~ok).sum())}
        for k in self.thresholds:
            out[f"add_s@{k:g}d"] = adds_recall(err, diam, k, ok)
        out["re_mean"], out["re_median"] = _mean(re[ok]), _median(re[ok])
        out["te_mean"], out["te_median"] = _mean(te[ok]), _median(te[ok])
        out["5deg5cm"] = float(((re < 5.0) & (te < 0.05) & ok).to(torch.float64).mean())
        proj = rows[:, _C["proj"]]
        out["proj_mean"] = _mean(proj[ok])
        out["proj@5px"] = float(((proj < 5.0) & ok).to(torch.float64).mean())
        if self.bop_errors:
            mssd_th = diam[:, None] * torch.tensor(MSSD_THRESHOLDS, dtype=torch.float64, device=rows.device)
            mspd_th = torch.tensor(MSPD_THRESHOLDS, dtype=torch.float64, device=rows.device) * (
                self.image_width / 640.0
            )
            out["ar_mssd"] = average_recall(rows[:, _C["mssd"]], mssd_th, ok)
            out["ar_mspd"] = average_recall(rows[:, _C["mspd"]], mspd_th, ok)
        out["time_ms"] = _mean(rows[:, _C["time_ms"]][~rows[:, _C["time_ms"]].isnan()])
        return out

    def compute(self) -> dict[str, Any]:
        """Return ``{"methods": {method: {"objects": {obj_id: figures}, "mean": figures}}, "normals": {...}, "masks": {...}}``."""
        methods = {}
        for method in self.methods:
            rows = self._rows(self._state(method), len(_COLS))
            ids = sorted({int(i) for i in rows[:, _C["obj_id"]].tolist()})
            objects = {o: self._summary(rows[rows[:, _C["obj_id"]] == o]) for o in ids}
            mean: dict[str, Any] = {}
            if objects:
                for key in next(iter(objects.values())):
                    values = [objects[o][key] for o in ids]
                    mean[key] = sum(values) if key in ("n", "failures") else _nanmean(values)
            methods[method] = {"objects": objects, "mean": mean}
        normal = self._rows("normal_rows", 2)
        n_ids = sorted({int(i) for i in normal[:, 0].tolist()})
        normals = {
            "objects": {o: self._normal_summary(normal[normal[:, 0] == o, 1]) for o in n_ids},
            "all": self._normal_summary(normal[:, 1]),
        }
        mask = self._rows("mask_rows", len(_MASK_COLS))
        m_ids = sorted({int(i) for i in mask[:, 0].tolist()})
        masks = {
            "objects": {o: self._mask_summary(mask[mask[:, 0] == o]) for o in m_ids},
            "all": self._mask_summary(mask),
        }
        return {"methods": methods, "normals": normals, "masks": masks}

    @staticmethod
    def _normal_summary(angles: Tensor) -> dict[str, Any]:
        out: dict[str, Any] = {"pixels": int(angles.numel())}
        out.update({k: float(v) for k, v in summarise_angles(angles).items()})
        return out

    @staticmethod
    def _mask_summary(rows: Tensor) -> dict[str, Any]:
        """ROIs; mean IoU (1 where both masks are empty); mean predicted and GT cells; share of empty predictions."""
        pred, gt, inter, union = (rows[:, _MASK_COLS.index(c)] for c in ("pred", "gt", "intersection", "union"))
        iou = torch.where(union > 0, inter / union.clamp_min(1.0), torch.ones_like(union))
        return {
            "rois": int(rows.shape[0]),
            "iou": _mean(iou),
            "pred_cells": _mean(pred),
            "gt_cells": _mean(gt),
            "empty_pred": _mean((pred == 0).to(torch.float64)),
        }

    def to_json(self) -> dict[str, Any]:
        """:meth:`compute` with object names as keys (``obj_id`` inside) and NaN as ``None`` (JSON-safe)."""

        def clean(value: Any) -> Any:
            if isinstance(value, float) and not math.isfinite(value):
                return None
            if isinstance(value, dict):
                return {k: clean(v) for k, v in value.items()}
            return value

        res = self.compute()
        out: dict[str, Any] = {"methods": {}}
        for method, r in res["methods"].items():
            objects = {self._object_name(o): {"obj_id": o, **clean(v)} for o, v in r["objects"].items()}
            out["methods"][method] = {"objects": objects, "mean": clean(r["mean"])}
        for part in ("normals", "masks"):
            out[part] = {
                "objects": {self._object_name(o): {"obj_id": o, **clean(v)} for o, v in res[part]["objects"].items()},
                "all": clean(res[part]["all"]),
            }
        out["settings"] = {
            "thresholds": list(self.thresholds),
            "image_width": self.image_width,
            "units": "rates in [0, 1], re deg, te m, proj px, time ms",
        }
        return out


def _from_positional(
    obj_id: Tensor,
    R_pred: Tensor,
    t_pred: Tensor,
    success: Tensor,
    R_gt: Tensor,
    t_gt: Tensor,
    points: Tensor,
    diameter: Tensor,
    symmetric: Tensor,
    sym_R: Tensor | None,
    sym_t: Tensor | None,
    K: Tensor,
    time_ms: Tensor | None = None,
) -> tuple[PoseEstimates, PoseTargets]:
    """The structured arguments of :meth:`PoseEvaluator.update`'s positional form."""
    return (
        PoseEstimates(R_pred, t_pred, success, time_ms),
        PoseTargets(obj_id, R_gt, t_gt, points, diameter, symmetric, K, sym_R, sym_t),
    )
