"""Output-grid targets: the cost of coverage targets in ``make_sample`` and the accuracy of the ways to compute them.

Prints one JSON line. On simulated fork and knife frames (the demo's half-resolution camera, the
frame window a dataset reads, training zoom-in), per ROI geometry (``in -> out``):

- ``ms_nearest`` / ``ms_coverage``: median milliseconds of one ``make_sample`` with
  ``targets="nearest"`` (the centre pixel's mask, bilinear NOCS among valid pixels) and
  ``targets="coverage"`` (the exact box filter of a summed-area table), interleaved in this
  process, and their ratio;
- ``exact_mask_ms``: the exact covered fraction of the mask alone (``crop_roi_coverage``);
  ``supersample_<n>``: the covered fraction estimated instead from ``n x n`` nearest taps per
  cell (``crop_roi`` at ``n·s`` then an ``n x n`` mean): its median cost and its largest and mean
  absolute error against the exact fraction over the object's cells (cells with any coverage);
- ``nearest_lost``: the share of the cells with exact coverage >= 0.25 that the nearest target
  marks empty, and ``nearest_cells`` / ``coverage_cells`` the mean object cells per ROI (mask > 0.5
  and > 0).

Usage: ``python benchmarks/targets.py [--frames 6] [--repeats 5] [--threads 1]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace

import numpy as np
import torch

from pppkit.data import ObjectMeta, make_sample
from pppkit.geometry import RoiConfig, clip_window, crop_roi, crop_roi_coverage
from pppkit.sim import DEFAULT_CAMERA, get_object, render_frame

GEOMETRIES = ((64, 16), (64, 32), (128, 32))


def _frames(names: list[str], count: int) -> list[dict]:
    camera = DEFAULT_CAMERA.scaled(0.5)
    out = []
    for name in names:
        obj = get_object(name, num_points=100)
        meta = ObjectMeta.from_object(obj)
        for i in range(count):
            fr = render_frame(obj, seed=(0, obj.obj_id, i), camera=camera)
            if fr.px_count_visib == 0:
                continue
            out.append({"frame": fr, "meta": meta, "bbox": fr.bbox_visib.astype(np.float64)})
    return out


def _window_args(item: dict, roi: RoiConfig) -> tuple[tuple, dict]:
    fr = item["frame"]
    H, W = fr.mask_visib.shape
    x0, y0, x1, y1 = clip_window(roi.window(item["bbox"], zoom_in=True), H, W)
    args = (
        torch.from_numpy(np.ascontiguousarray(fr.quad[..., y0:y1, x0:x1])).float(),
        torch.from_numpy(np.ascontiguousarray(fr.mask_visib[y0:y1, x0:x1])),
        torch.from_numpy(np.ascontiguousarray(fr.normals[:, y0:y1, x0:x1])).float(),
        torch.from_numpy(np.ascontiguousarray(fr.nocs[:, y0:y1, x0:x1])).float(),
        torch.from_numpy(fr.R).double(),
        torch.from_numpy(fr.t).double(),
        torch.from_numpy(fr.K).double(),
        torch.from_numpy(item["bbox"]),
        item["meta"],
    )
    return args, {"origin": (x0, y0), "image_size": (H, W)}


def _time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=6, help="frames per object")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    items = _frames(["fork", "knife"], args.frames)
    result: dict = {"benchmark": "targets", "threads": args.threads, "rois": len(items)}
    for in_size, out_size in GEOMETRIES:
        roi = RoiConfig(in_size=in_size, out_size=out_size, zoom_scale=(0.9, 1.1))
        rois = {kind: replace(roi, targets=kind) for kind in ("nearest", "coverage")}
        ms = {kind: [] for kind in rois}
        sup_ms: dict[int, list[float]] = {n: [] for n in (2, 4, 8)}
        sup_err: dict[int, list[np.ndarray]] = {n: [] for n in sup_ms}
        lost, big, cells_near, cells_cov, exact_ms = 0, 0, [], [], []
        for item in items:
            a, kw = _window_args(item, roi)
            for kind in rois:  # interleaved: both see the same load
                gen = lambda: torch.Generator().manual_seed(1)  # noqa: E731
                ms[kind].append(
                    _time(
                        lambda k=kind: make_sample(*a, roi=rois[k], zoom_in=True, generator=gen(), **kw), args.repeats
                    )
                )
            near = make_sample(*a, roi=rois["nearest"], zoom_in=True, generator=gen(), **kw)
            cov = make_sample(*a, roi=rois["coverage"], zoom_in=True, generator=gen(), **kw)
            center = near["roi_center"][None] - torch.tensor(kw["origin"], dtype=torch.float32)
            size = near["roi_size"][None]
            valid = a[1].to(torch.float32)[None, None]
            exact = crop_roi_coverage(valid, valid, center, size, out_size)[1][0, 0]
            assert torch.allclose(exact, cov["mask"][0], atol=1e-6)
            obj = exact > 0
            exact_ms.append(_time(lambda: crop_roi_coverage(valid, valid, center, size, out_size), args.repeats))
            for n in sup_ms:
                est = lambda n=n: torch.nn.functional.avg_pool2d(
                    crop_roi(valid, center, size, n * out_size, mode="nearest"), n
                )  # noqa: E731
                sup_ms[n].append(_time(est, args.repeats))
                sup_err[n].append((est()[0, 0] - exact)[obj].abs().numpy())
            lost += int(((exact >= 0.25) & (near["mask"][0] == 0)).sum())
            big += int((exact >= 0.25).sum())
            cells_near.append(int((near["mask"] > 0.5).sum()))
            cells_cov.append(int((cov["mask"] > 0).sum()))
        med = {k: statistics.median(v) for k, v in ms.items()}
        entry = {
            "ms_nearest": round(med["nearest"], 3),
            "ms_coverage": round(med["coverage"], 3),
            "coverage_over_nearest": round(med["coverage"] / med["nearest"], 3),
            "exact_mask_ms": round(statistics.median(exact_ms), 3),
            "nearest_lost": round(lost / max(big, 1), 3),
            "nearest_cells": round(statistics.mean(cells_near), 1),
            "coverage_cells": round(statistics.mean(cells_cov), 1),
        }
        for n in sup_ms:
            err = np.concatenate(sup_err[n])
            entry[f"supersample_{n}"] = {
                "ms": round(statistics.median(sup_ms[n]), 3),
                "max_abs_err": round(float(err.max()), 4),
                "mean_abs_err": round(float(err.mean()), 4),
            }
        result[f"{in_size}->{out_size}"] = entry
    print(json.dumps(result))


if __name__ == "__main__":
    main()
