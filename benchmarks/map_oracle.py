"""Which predicted map limits the pose: both solvers on predicted and on ground-truth maps of trained checkpoints; prints one JSON line.

Per checkpoint, on its test split (the data and ROI of its training run, as ``pppkit-eval`` reads
them), ADD(-S)@0.1d (%), the median rotation error (degrees) and the median translation error
(mm), over the solved ROIs, of:

- ``patch``: Patch-PnP on the predicted maps (the evaluation's figure);
- ``patch_gt_geometry``: Patch-PnP with the ground-truth NOCS and normals inside the ground-truth
  mask (:func:`~pppkit.training.teacher_maps` on every ROI, the input the teacher curriculum gives
  the head; the mask logits stay predicted);
- ``patch_gt``: Patch-PnP with every map ground truth: those NOCS and normals and the ground-truth
  coverage as the mask (its logit, clamped to [1e-4, 1 - 1e-4]); the same as ``patch_gt_geometry``
  for a head that does not read the mask (``mask_attention="none"``, the default);
- ``patch_R_gt_t`` / ``patch_t_gt_R``: Patch-PnP's rotation with the ground-truth translation, and
  its translation with the ground-truth rotation (on the predicted maps): which half of the pose
  the ADD(-S) misses come from;
- ``hybrid`` / ``hybrid_gt_nocs``: Patch-PnP's rotation with the translation fitted to the predicted
  (or the ground-truth) NOCS inside the predicted mask (:func:`~pppkit.pnp.dense_fit_translation`,
  its defaults): whether the NOCS give a better translation than the head for the head's rotation;
- ``patch_refined`` / ``patch_refined_gt_nocs``: Patch-PnP's pose refined by 5 Gauss–Newton steps
  on the reprojection error of the predicted (or ground-truth) NOCS inside the predicted mask, each
  cell weighted by its predicted coverage (:func:`~pppkit.pnp.gauss_newton_refine`);
- ``ransac``: RANSAC-PnP on the predicted NOCS inside the predicted mask (the evaluation's figure);
- ``ransac_gt_mask``: the predicted NOCS inside the ground-truth mask (its coverage in place of the
  predicted probability);
- ``ransac_gt_nocs``: the ground-truth NOCS inside the predicted mask;
- ``ransac_gt``: both ground truth: the classical solver's ceiling at this map size and these thresholds;
- ``ransac_stretched``: RANSAC-PnP on the predicted NOCS stretched about the box centre by 1 / slope
  per axis, the slope (``nocs_slope``, below) fitted on the checkpoint's validation split: whether
  undoing the slope, as a uniform shrink would be undone, helps the classical solver.

It also reports the NOCS error of the prediction on the covered cells (``nocs_error_mm``: mean and
median distance in the object frame, NOCS difference times the object's extents), the slope of the
predicted against the true NOCS per model axis on those cells (``nocs_slope``: least squares through
the box centre; below 1, the predicted model points spread less than the true ones along that axis), the slope the other
way round (``nocs_slope_reverse``: the true against the predicted; near 1 for predictions that are
the conditional mean of the truth, whose ``nocs_slope`` is below 1 wherever they are uncertain),
Patch-PnP's translation error split into depth and lateral parts (``patch_translation_mm``:
medians of the error along the camera's z axis and of the error in x, y) and the median signed
depth error of Patch-PnP and RANSAC-PnP (``depth_signed_median_mm``: negative is too close to the
camera), and Patch-PnP's depth error per quartile of the ROI side (``patch_depth_by_roi_side``: a
small box, a thin object seen along its length, has a large zoom ratio, so a given error of the
head's δz is a larger depth error there). RANSAC-PnP runs
with the configured setting (``conf/pnp/patch.yaml``) unless ``--mask-threshold`` /
``--reproj-threshold`` are given.

Usage: ``python benchmarks/map_oracle.py CKPT [CKPT ...] [--mask-threshold 0.3] [--reproj-threshold 6] [--threads 2] [--plot depth.png]``
(the network's pass over the test ROIs dominates: about 25 ms per ROI at the demo size on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from ransac_params import check_checkpoints, checkpoint_data, default_ransac

from pppkit.metrics import PoseEstimates, PoseEvaluator, PoseTargets
from pppkit.pnp import (
    coverage_weights,
    dense_correspondences,
    dense_fit_translation,
    dense_ransac_pnp,
    gauss_newton_refine,
)
from pppkit.reporting.pictures import save_figure
from pppkit.training import teacher_maps

METHODS = (
    "patch",
    "patch_gt_geometry",
    "patch_gt",
    "patch_R_gt_t",
    "patch_t_gt_R",
    "hybrid",
    "hybrid_gt_nocs",
    "patch_refined",
    "patch_refined_gt_nocs",
    "ransac",
    "ransac_gt_mask",
    "ransac_gt_nocs",
    "ransac_gt",
    "ransac_stretched",
)


class _Patch:
    """Patch-PnP's decoded pose as a result (non-finite poses are failures)."""

    def __init__(self, R: torch.Tensor, t: torch.Tensor) -> None:
        self.R, self.t = R, t
        self.success = torch.isfinite(R).flatten(1).all(1) & torch.isfinite(t).all(1)


def _unless_empty(R: torch.Tensor, t: torch.Tensor, weights: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """NaN poses (failures) for ROIs without a weighted cell: Gauss-Newton has nothing to refine there."""
    some = (weights > 0).sum(1) >= 3
    return R.where(some[:, None, None], torch.nan), t.where(some[:, None], torch.nan)


def centred_products(nocs: torch.Tensor, batch: Mapping[str, Any]) -> torch.Tensor:
    """Per axis, Σ predicted·true, Σ true² and Σ predicted² of the NOCS about the box centre on the covered cells: (3, 3)."""
    covered = batch["mask"][:, 0] > 0.5
    predicted, true = ((m - 0.5).permute(0, 2, 3, 1)[covered] for m in (nocs, batch["nocs"]))
    return torch.stack(((predicted * true).sum(0), (true**2).sum(0), (predicted**2).sum(0)))


def depth_by_roi_side(sides: torch.Tensor, signed_mm: torch.Tensor) -> list[dict[str, float]]:
    """Per quartile of the ROI side (pixels): its median side and the median absolute and signed depth error (mm)."""
    bins = torch.bucketize(sides, torch.quantile(sides, sides.new_tensor([0.25, 0.5, 0.75])))
    return [
        {
            "side_median_px": round(float(sides[bins == k].median()), 1),
            "abs_median_mm": round(float(signed_mm[bins == k].abs().nanmedian()), 1),
            "signed_median_mm": round(float(signed_mm[bins == k].nanmedian()), 1),
        }
        for k in range(4)
    ]


@torch.no_grad()
def validation_slope(net: torch.nn.Module, loader: Any) -> torch.Tensor:
    """The slope of the predicted against the true NOCS per axis on the covered cells of ``loader``'s ROIs: (3,)."""
    dot, square, _ = sum(centred_products(net.maps(batch).nocs, batch) for batch in loader)
    return dot / square


@torch.no_grad()
def oracle(path: str, ransac: Mapping[str, Any]) -> dict[str, Any]:
    """Every method of :data:`METHODS` on the checkpoint's test ROIs, and the predicted NOCS's error on the covered cells."""
    net, dm = checkpoint_data(path)
    stretch = 1.0 / validation_slope(net, dm.val_dataloader())
    evaluator = PoseEvaluator(methods=METHODS, bop_errors=False)
    errors_mm: list[torch.Tensor] = []
    lateral_mm: list[torch.Tensor] = []
    signed_depth_mm: dict[str, list[torch.Tensor]] = {"patch": [], "ransac": []}
    roi_sides: list[torch.Tensor] = []
    products: list[torch.Tensor] = []
    for batch in dm.test_dataloader():
        maps = net.maps(batch)
        everyone = torch.ones(batch["quad"].shape[0], dtype=torch.bool)
        frame = (batch["K"], batch["roi_center"], batch["roi_size"])
        gt_geometry = teacher_maps(maps, batch, everyone)
        gt_all = gt_geometry._replace(mask_logits=torch.logit(batch["mask"].to(maps.mask_logits.dtype), eps=1e-4))
        heads = {
            name: net.head(inputs, batch)
            for name, inputs in (("patch", maps), ("patch_gt_geometry", gt_geometry), ("patch_gt", gt_all))
        }
        poses: dict[str, Any] = {name: _Patch(*net.decode_pose(out, *frame)) for name, out in heads.items()}
        poses["patch_R_gt_t"] = _Patch(poses["patch"].R, batch["t"].to(poses["patch"].t.dtype))
        poses["patch_t_gt_R"] = _Patch(batch["R"].to(poses["patch"].R.dtype), poses["patch"].t)
        predicted_mask = torch.sigmoid(maps.mask_logits)
        for name, nocs in (("hybrid", maps.nocs), ("hybrid_gt_nocs", batch["nocs"])):
            poses[name] = dense_fit_translation(
                heads["patch"].R_allo, poses["patch"].t, nocs, predicted_mask, batch["extents"], *frame
            )
        for name, nocs in (("patch_refined", maps.nocs), ("patch_refined_gt_nocs", batch["nocs"])):
            points_3d, points_2d = dense_correspondences(nocs, batch["extents"], batch["roi_center"], batch["roi_size"])
            # gauss_newton_refine's weights scale the residuals: the square root of the coverage weighs the squared errors by it
            weights = coverage_weights(predicted_mask, ransac["mask_threshold"]).sqrt()
            R, t = gauss_newton_refine(poses["patch"].R, poses["patch"].t, points_3d, points_2d, batch["K"], weights)
            poses[name] = _Patch(*_unless_empty(R, t, weights))
        for name, nocs, mask in (
            ("ransac", maps.nocs, predicted_mask),
            ("ransac_gt_mask", maps.nocs, batch["mask"]),
            ("ransac_gt_nocs", batch["nocs"], predicted_mask),
            ("ransac_gt", batch["nocs"], batch["mask"]),
        ):
            poses[name] = dense_ransac_pnp(nocs, mask, batch["extents"], *frame, **ransac)
        stretched = 0.5 + (maps.nocs - 0.5) * stretch[None, :, None, None].to(maps.nocs.dtype)
        poses["ransac_stretched"] = dense_ransac_pnp(stretched, predicted_mask, batch["extents"], *frame, **ransac)
        for name, values in signed_depth_mm.items():
            values.append(1000.0 * (poses[name].t[:, 2] - batch["t"][:, 2]))
        targets = PoseTargets.from_batch(batch)
        t_error = 1000.0 * (poses["patch"].t - batch["t"])
        lateral_mm.append(torch.linalg.vector_norm(t_error[:, :2], dim=1))
        roi_sides.append(batch["roi_size"])
        for name, result in poses.items():
            evaluator.update(name, PoseEstimates.from_result(result), targets)
        covered = batch["mask"][:, 0] > 0.5
        distance = (((maps.nocs - batch["nocs"]) * batch["extents"][:, :, None, None]) ** 2).sum(1).sqrt()
        errors_mm.append(1000.0 * distance[covered])
        products.append(centred_products(maps.nocs, batch))
    methods = evaluator.compute()["methods"]
    errors = torch.cat(errors_mm)
    dot, square, predicted_square = torch.stack(products).sum(0)
    return {
        **{
            name: {
                "add_s@0.1d": round(100 * methods[name]["mean"]["add_s@0.1d"], 1),
                "re_median_deg": round(methods[name]["mean"]["re_median"], 1),
                "te_median_mm": round(1000 * methods[name]["mean"]["te_median"], 1),
            }
            for name in METHODS
        },
        "rois": methods["patch"]["mean"]["n"],
        "nocs_error_mm": {"mean": round(float(errors.mean()), 1), "median": round(float(errors.median()), 1)},
        "patch_translation_mm": {
            "depth_median": round(float(torch.cat(signed_depth_mm["patch"]).abs().nanmedian()), 1),
            "lateral_median": round(float(torch.cat(lateral_mm).nanmedian()), 1),
        },
        "covered_cells": int(errors.numel()),
        "nocs_slope": [round(float(v), 3) for v in dot / square],
        "nocs_slope_reverse": [round(float(v), 3) for v in dot / predicted_square],
        "nocs_slope_validation": [round(float(v), 3) for v in 1.0 / stretch],
        "patch_depth_by_roi_side": depth_by_roi_side(torch.cat(roi_sides), torch.cat(signed_depth_mm["patch"])),
        "depth_signed_median_mm": {
            name: round(float(torch.cat(values).nanmedian()), 1) for name, values in signed_depth_mm.items()
        },
    }


def plot_depth_by_roi_side(results: Mapping[str, Mapping[str, Any]], out_png: str) -> None:
    """Patch-PnP's median absolute depth error per quartile of the ROI side, one line per checkpoint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for path, result in results.items():
        rows = result["patch_depth_by_roi_side"]
        run = Path(path).parent.parent.name if Path(path).parent.name == "checkpoints" else path  # the run's folder
        ax.plot([r["side_median_px"] for r in rows], [r["abs_median_mm"] for r in rows], "o-", label=run)
    ax.set_xlabel("ROI side, median of the quartile (image pixels)")
    ax.set_ylabel("Patch-PnP |depth error|, median (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, out_png)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="pppkit-train checkpoints (best.ckpt)")
    parser.add_argument("--mask-threshold", type=float, default=None, help="RANSAC-PnP's (default: the configured)")
    parser.add_argument("--reproj-threshold", type=float, default=None, help="RANSAC-PnP's (default: the configured)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--plot", default=None, help="also draw Patch-PnP's depth error by ROI side into this PNG")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    check_checkpoints(parser, args.checkpoints)
    ransac = default_ransac()
    for key, value in (("mask_threshold", args.mask_threshold), ("reproj_threshold", args.reproj_threshold)):
        if value is not None:
            ransac[key] = value
    results = {os.path.relpath(path): oracle(path, ransac) for path in args.checkpoints}
    if args.plot:
        plot_depth_by_roi_side(results, args.plot)
    print(
        json.dumps(
            {
                "benchmark": "map_oracle",
                "ransac": {k: ransac[k] for k in ("mask_threshold", "reproj_threshold")},
                "checkpoints": results,
                "median_over_checkpoints": {
                    name: round(statistics.median(r[name]["add_s@0.1d"] for r in results.values()), 2)
                    for name in METHODS
                },
            }
        )
    )


if __name__ == "__main__":
    main()
