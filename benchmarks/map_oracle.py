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
- ``ransac_gt``: both ground truth: the classical solver's ceiling at this map size and these thresholds.

It also reports the NOCS error of the prediction on the covered cells (``nocs_error_mm``: mean and
median distance in the object frame, NOCS difference times the object's extents), the slope of the
predicted against the true NOCS per model axis on those cells (``nocs_slope``: least squares through
the box centre; below 1, the predicted model points are shrunk along that axis) and Patch-PnP's
translation error split into depth and lateral parts (``patch_translation_mm``: medians of the
error along the camera's z axis and of the error in x, y). RANSAC-PnP runs
with the configured setting (``conf/pnp/patch.yaml``) unless ``--mask-threshold`` /
``--reproj-threshold`` are given.

Usage: ``python benchmarks/map_oracle.py CKPT [CKPT ...] [--mask-threshold 0.3] [--reproj-threshold 6] [--threads 2]``
(the network's pass over the test ROIs dominates: about 25 ms per ROI at the demo size on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from collections.abc import Mapping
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


@torch.no_grad()
def oracle(path: str, ransac: Mapping[str, Any]) -> dict[str, Any]:
    """Every method of :data:`METHODS` on the checkpoint's test ROIs, and the predicted NOCS's error on the covered cells."""
    net, dm = checkpoint_data(path)
    evaluator = PoseEvaluator(methods=METHODS, bop_errors=False)
    errors_mm: list[torch.Tensor] = []
    depth_mm: list[torch.Tensor] = []
    lateral_mm: list[torch.Tensor] = []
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
        targets = PoseTargets.from_batch(batch)
        t_error = 1000.0 * (poses["patch"].t - batch["t"])
        depth_mm.append(t_error[:, 2].abs())
        lateral_mm.append(torch.linalg.vector_norm(t_error[:, :2], dim=1))
        for name, result in poses.items():
            evaluator.update(name, PoseEstimates.from_result(result), targets)
        covered = batch["mask"][:, 0] > 0.5
        distance = (((maps.nocs - batch["nocs"]) * batch["extents"][:, :, None, None]) ** 2).sum(1).sqrt()
        errors_mm.append(1000.0 * distance[covered])
        centred = [(m - 0.5).permute(0, 2, 3, 1)[covered] for m in (maps.nocs, batch["nocs"])]
        products.append(torch.stack(((centred[0] * centred[1]).sum(0), (centred[1] ** 2).sum(0))))
    methods = evaluator.compute()["methods"]
    errors = torch.cat(errors_mm)
    dot, square = torch.stack(products).sum(0)  # per axis: Σ predicted·true and Σ true² of the centred NOCS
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
            "depth_median": round(float(torch.cat(depth_mm).nanmedian()), 1),
            "lateral_median": round(float(torch.cat(lateral_mm).nanmedian()), 1),
        },
        "covered_cells": int(errors.numel()),
        "nocs_slope": [round(float(v), 3) for v in dot / square],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="pppkit-train checkpoints (best.ckpt)")
    parser.add_argument("--mask-threshold", type=float, default=None, help="RANSAC-PnP's (default: the configured)")
    parser.add_argument("--reproj-threshold", type=float, default=None, help="RANSAC-PnP's (default: the configured)")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    check_checkpoints(parser, args.checkpoints)
    ransac = default_ransac()
    for key, value in (("mask_threshold", args.mask_threshold), ("reproj_threshold", args.reproj_threshold)):
        if value is not None:
            ransac[key] = value
    results = {os.path.relpath(path): oracle(path, ransac) for path in args.checkpoints}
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
