"""Test-set evaluation of a PPP-Net: both solvers side by side, per-stage timing, BOP CSVs and pictures."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from tqdm.auto import tqdm

from pppkit.config import plain
from pppkit.inference.rois import METHODS, STAGES, RoiPrediction, predict_rois
from pppkit.io import bop_dataset_name, bop_results_filename, bop_rows, write_bop_results
from pppkit.metrics import PoseEstimates, PoseEvaluator, PoseTargets, add_or_adds
from pppkit.reporting.pictures import (
    draw_box_overlay,
    normals_to_rgb,
    overlay_title,
    save_overlays,
    save_sheet,
    to_display,
)
from pppkit.reporting.provenance import check_known_objects, describe_evaluation, describe_line
from pppkit.reporting.report import evaluator_markdown, primary_score, write_report
from pppkit.reporting.result import EvalResult

__all__ = ["EvalOutcome", "EvalResult", "evaluate", "evaluate_net", "move_batch"]


def move_batch(batch: Mapping[str, Any], device: torch.device | str) -> dict[str, Any]:
    """Move every tensor of a batch dict to ``device`` (other values unchanged).

    Example:
        >>> move_batch({"a": torch.zeros(1), "b": 3}, "cpu")["b"]
        3
    """
    return {k: (v.to(device) if isinstance(v, Tensor) else v) for k, v in batch.items()}


def _nocs_rgb(nocs: Tensor, mask: Tensor) -> np.ndarray:
    """NOCS (3, s, s) in [0, 1] → float RGB image, black outside ``mask``."""
    return (nocs.clamp(0, 1) * (mask > 0.5)).permute(1, 2, 0).float().cpu().numpy()


def _sheet_row(batch: Mapping[str, Tensor], pred: RoiPrediction, i: int) -> list[np.ndarray]:
    """One row of the sheet: input, DOLP, AOLP, priors N_d / N_s1, normals pred/GT, NOCS pred/GT."""
    import matplotlib

    S = batch["quad"].shape[-1]
    intensity = batch["quad"][i].mean(0)
    blank = np.zeros((S, S, 3), dtype=np.uint8)
    priors = pred.output.priors
    if priors is not None:
        dolp = priors.dolp[i].mean(0).clamp(0, 1).cpu().numpy()
        aolp = (priors.aolp[i].mean(0) / math.pi).clamp(0, 1).cpu().numpy()
        dolp_rgb = (matplotlib.colormaps["viridis"](dolp)[..., :3] * 255).astype(np.uint8)
        aolp_rgb = (matplotlib.colormaps["hsv"](aolp)[..., :3] * 255).astype(np.uint8)
        n_d = normals_to_rgb(priors.normals_diffuse[i])
        n_s1 = normals_to_rgb(priors.normals_specular1[i])
    else:
        dolp_rgb = aolp_rgb = n_d = n_s1 = blank
    mask_pred = (torch.sigmoid(pred.output.mask_logits[i]) > 0.5).float()
    mask_gt = batch["mask"][i]
    blank_s = np.zeros((mask_gt.shape[-1],) * 2 + (3,), dtype=np.uint8)
    normals_pred = blank_s if pred.output.normals is None else normals_to_rgb(pred.output.normals[i], mask_pred)
    return [
        to_display(intensity),
        dolp_rgb,
        aolp_rgb,
        n_d,
        n_s1,
        normals_pred,
        normals_to_rgb(batch["normals"][i], mask_gt),
        _nocs_rgb(pred.output.nocs[i], mask_pred),
        _nocs_rgb(batch["nocs"][i], mask_gt),
    ]


def _ids(batch: Mapping[str, Any], key: str, B: int) -> Tensor:
    value = batch.get(key)
    return torch.zeros(B, dtype=torch.int64) if value is None else torch.as_tensor(value).reshape(B).cpu()


def _first_rois(batch: dict[str, Any], keep: int) -> dict[str, Any]:
    """The first ``keep`` ROIs of a batch (per-ROI tensors cut, other values as they are)."""
    B = batch["quad"].shape[0]
    return {k: (v[:keep] if isinstance(v, Tensor) and v.shape[:1] == (B,) else v) for k, v in batch.items()}


@dataclass
class _Pictures:
    """The first ``overlays`` ROIs drawn with GT and predicted boxes, the first ``sheet`` ROIs' map sheet."""

    overlays: int
    sheet: int
    object_names: Mapping[int, str]
    overlay_images: list[np.ndarray] = field(default_factory=list)
    overlay_labels: list[str] = field(default_factory=list)
    sheet_rows: list[list[np.ndarray]] = field(default_factory=list)
    sheet_labels: list[str] = field(default_factory=list)

    def add(self, batch: Mapping[str, Any], pred: RoiPrediction, primary: str) -> None:
        """Draw what is still missing from this batch, with the ``primary`` solver's poses."""
        res, B = pred.poses[primary], batch["quad"].shape[0]
        im_ids = _ids(batch, "im_id", B)
        shown = min(B, max(self.overlays - len(self.overlay_images), 0))
        if shown:
            errors = add_or_adds(
                res.R[:shown],
                res.t[:shown],
                batch["R"][:shown],
                batch["t"][:shown],
                batch["points"][:shown],
                batch["symmetric"][:shown],
            )
        for i in range(B):
            obj_id = int(batch["obj_id"][i])
            name = self.object_names.get(obj_id, f"obj {obj_id}")
            if i < shown:
                image = to_display(batch["quad"][i].mean(0))
                self.overlay_images.append(
                    draw_box_overlay(
                        image, batch["K_roi"][i], batch["extents"][i], batch["R"][i], batch["t"][i], res.R[i], res.t[i]
                    )
                )
                self.overlay_labels.append(
                    overlay_title(name, int(im_ids[i]), float(errors[i]), float(batch["diameter"][i]))
                )
            if len(self.sheet_rows) < self.sheet:
                self.sheet_rows.append(_sheet_row(batch, pred, i))
                self.sheet_labels.append(f"{name} im {int(im_ids[i])}")

    def save(self, out: Path, primary: str) -> dict[str, Path]:
        """Write ``pictures/overlays_<primary>.png`` and ``pictures/sheet.png``; name → path."""
        files = {}
        if self.overlay_images:
            files["overlays"] = save_overlays(
                out / "pictures" / f"overlays_{primary}.png", self.overlay_images, self.overlay_labels
            )
        if self.sheet_rows:
            files["sheet"] = save_sheet(out / "pictures" / "sheet.png", self.sheet_rows, self.sheet_labels)
        return files


@torch.no_grad()
def evaluate(
    net: torch.nn.Module,
    batches: Iterable[Mapping[str, Any]],
    out_dir: str | Path | None = None,
    *,
    methods: Sequence[str] = METHODS,
    primary: str = "patch",
    ransac: Mapping[str, Any] | None = None,
    object_names: Mapping[int, str] | None = None,
    device: torch.device | str = "cpu",
    max_samples: int | None = None,
    overlays: int = 8,
    sheet: int = 4,
    bop_dataset: str = "sim",
    split: str = "test",
    method_name: str = "pppnet",
    progress: bool = True,
    total: int | None = None,
) -> EvalResult:
    """Evaluate ``net`` on ROI batches with every solver; optionally write BOP CSVs and pictures.

    Args:
        net: ``PPPNet``; put in eval mode here (BatchNorm statistics, no dropout).
        batches: iterable of ROI batches (a test DataLoader).
        out_dir: where to write the BOP results ``<method_name>-<solver>_<dataset>-<split>.csv``
            (e.g. ``pppnet-patch_sim-test.csv``) and ``pictures/``; None writes nothing.
        methods: solvers, ``"patch"`` and/or ``"ransac"``.
        primary: solver drawn in the box overlays.
        ransac: kwargs of :func:`pppkit.pnp.dense_ransac_pnp`.
        object_names: obj_id → name for the tables.
        device: device to run on.
        max_samples: stop after this many ROIs (None = all).
        overlays: number of ROIs drawn with GT (green) and predicted (blue) 3D boxes.
        sheet: number of ROIs in the input / priors / normals / NOCS sheet.
        bop_dataset: dataset part of the BOP file names, mapped by :func:`pppkit.io.bop_dataset_name`
            (characters other than letters and digits dropped: ``my_sim`` -> ``mysim``).
        split, method_name: parts of the BOP file names (letters and digits; the method also '-').
        progress: show a tqdm bar.
        total: number of batches, for the bar.

    Returns:
        :class:`EvalResult`.
    """
    if primary not in methods:
        raise ValueError(f"primary: {primary!r} is not among methods {tuple(methods)}")
    # Checked before the work: a name the BOP toolkit cannot parse raises here, naming the part.
    bop_names = {m: bop_results_filename(f"{method_name}-{m}", bop_dataset_name(bop_dataset), split) for m in methods}
    net = net.to(device).eval()
    evaluator = PoseEvaluator(methods=tuple(methods), object_names=dict(object_names) if object_names else None)
    stage_times: dict[str, list[float]] = defaultdict(list)
    collected: dict[str, dict[str, list[Any]]] = {m: defaultdict(list) for m in methods}
    pictures = _Pictures(overlays, sheet, object_names or {})
    seen = 0
    bar = tqdm(batches, total=total, desc="eval", unit="batch", disable=not progress, leave=False)
    for raw in bar:
        batch = move_batch(raw, device)
        B = batch["quad"].shape[0]
        if max_samples is not None:
            if seen >= max_samples:
                break
            if seen + B > max_samples:
                batch, B = _first_rois(batch, max_samples - seen), max_samples - seen
        pred = predict_rois(net, batch, methods, ransac)
        for stage, ms in pred.time_ms.items():
            stage_times[stage].append(ms)
        for method, res in pred.poses.items():
            evaluator.update(method, PoseEstimates.from_result(res), PoseTargets.from_batch(batch))
            c = collected[method]
            c["obj_id"].append(_ids(batch, "obj_id", B))
            c["scene_id"].append(_ids(batch, "scene_id", B))
            c["im_id"].append(_ids(batch, "im_id", B))
            c["R"].append(res.R.cpu())
            c["t"].append(res.t.cpu())
            c["success"].append(res.success.cpu())
        if pred.output.normals is not None:
            evaluator.update_normals(batch["obj_id"], pred.output.normals, batch["normals"], batch["mask"])
        evaluator.update_masks(batch["obj_id"], pred.output.mask_logits.sigmoid(), batch["mask"])
        pictures.add(batch, pred, primary)
        seen += B

    if seen == 0:
        raise ValueError("evaluate: the test set yielded no ROIs")
    poses = {m: {k: torch.cat(v).numpy() for k, v in c.items()} for m, c in collected.items()}
    timing = {s: float(np.median(stage_times[s])) for s in STAGES if stage_times.get(s)}
    result = EvalResult(
        metrics=evaluator.to_json(),
        timing_ms=timing,
        num_rois=seen,
        details_md=evaluator_markdown(evaluator),
        poses=poses,
    )
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        shared_ms = timing.get("network", 0.0)
        for method, p in poses.items():
            result.files[f"bop_{method}"] = _write_bop(out / bop_names[method], p, shared_ms + timing.get(method, 0.0))
        result.files.update(pictures.save(out, primary))
    return result


def _write_bop(path: Path, p: Mapping[str, np.ndarray], roi_ms: float) -> Path:
    """BOP CSV of one solver; the time of an image is the per-ROI time × its number of ROIs (seconds)."""
    per_image: dict[tuple[int, int], int] = defaultdict(int)
    for s, i in zip(p["scene_id"].tolist(), p["im_id"].tolist()):
        per_image[(s, i)] += 1
    times = [per_image[(s, i)] * roi_ms * 1e-3 for s, i in zip(p["scene_id"].tolist(), p["im_id"].tolist())]
    rows = bop_rows(p["scene_id"], p["im_id"], p["obj_id"], p["R"], p["t"], time=times, success=p["success"])
    write_bop_results(path, rows)
    return path


@dataclass
class EvalOutcome:
    """Result of an evaluation run: the measurements, the report dict and the files written."""

    result: EvalResult
    report: dict[str, Any]
    score: float | None
    files: dict[str, Path] = field(default_factory=dict)


def evaluate_net(
    net: torch.nn.Module,
    datamodule: Any,
    eval_cfg: Mapping[str, Any],
    pnp_cfg: Mapping[str, Any],
    out_dir: str | Path,
    *,
    objects: Sequence[Mapping[str, Any]] = (),
    meta: Mapping[str, Any] | None = None,
    device: str = "cpu",
    progress: bool = True,
    trained_on: Mapping[str, Any] | None = None,
) -> EvalOutcome:
    """Evaluate a network on the DataModule's test split; write report.md/json, BOP CSVs and pictures.

    Prints first what is evaluated (dataset path, split, ROI count, objects, the dataset's
    fingerprint and whether it is the training data's: :func:`~pppkit.reporting.provenance.describe_line`)
    and records it in the report; refuses (``ValueError``) data holding objects that are not in
    ``objects`` (the model's; empty = unchecked). ``trained_on``: the checkpoint's data record.
    """
    out_dir = Path(out_dir)
    split = str(eval_cfg["split"])
    datamodule.setup("test" if split == "test" else "validate")
    loader = datamodule.test_dataloader() if split == "test" else datamodule.val_dataloader()
    dataset = getattr(loader, "dataset", None)
    max_samples = eval_cfg.get("max_samples")
    num_rois = len(dataset) if hasattr(dataset, "__len__") else 0
    facts = describe_evaluation(
        datamodule, dataset, split, num_rois if max_samples is None else min(num_rois, int(max_samples)), trained_on
    )
    check_known_objects(objects, facts["objects"], facts["dataset"])
    print(describe_line(facts), flush=True)
    names = {int(o["obj_id"]): str(o["name"]) for o in objects}
    result = evaluate(
        net,
        loader,
        out_dir,
        methods=tuple(pnp_cfg["methods"]),
        primary=str(pnp_cfg["primary"]),
        ransac=plain(pnp_cfg["ransac"]),
        object_names=names or None,
        device=device,
        max_samples=max_samples,
        overlays=int(eval_cfg.get("overlays", 8)),
        sheet=int(eval_cfg.get("sheet", 4)),
        bop_dataset=str(eval_cfg.get("bop_dataset", "sim")),
        split=split,
        progress=progress,
        total=len(loader) if hasattr(loader, "__len__") else None,
    )
    evaluated = {
        "dataset": facts["dataset"],
        "objects": ", ".join(o["name"] for o in facts["objects"]),
        "fingerprint": facts["fingerprint"],
        "fingerprint_vs_training": facts["fingerprint_vs_training"],
    }
    info = {
        "split": split,
        "num_rois": result.num_rois,
        "primary": str(pnp_cfg["primary"]),
        **evaluated,
        **plain(dict(meta or {})),
    }
    report, files = write_report(out_dir, result, info)
    return EvalOutcome(result, report, primary_score(report, str(pnp_cfg["primary"])), {**result.files, **files})
