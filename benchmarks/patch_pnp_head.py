"""Patch-PnP alone on ground-truth maps: how fast each head configuration learns the rotation; prints one JSON line.

The learned PnP head is what limits a short PPP-Net training run (the dense maps become usable for
RANSAC-PnP long before Patch-PnP leaves the mean pose). This benchmark takes the decoder out of
the question: it trains :class:`pppkit.pnp.PatchPnP` on the *ground-truth* NOCS, normals and 2D
coordinates of a rendered dataset's training ROIs (the demo's zoom-in; ``--size``: the maps of
``conf/model/size/small.yaml``, 16 x 16, or another size's, e.g. ``small32``, 32 x 32) with
:class:`pppkit.losses.PoseLoss`, AdamW, 50 warm-up steps then cosine to 1 %, batch 16, and
reports the median allocentric rotation error (symmetry aware, degrees) on held-out ROIs (the
last training ROIs beyond ``--train-rois`` plus the validation split) every 200 steps, and the
mean absolute SITE error and the median relative depth error (``depth_rel_err_median``,
``|δ̂z − δz| / δz``, the decoded depth's; ``depth_rel_err_median_train`` on the training ROIs) at
the end. Every variant runs in the same process from the same seed on the same ROIs;
``reference`` is the size's own head with the paper's loss weights, ``wide_w_rot_3`` the head and
rotation weight ``experiment=demo`` trains (at its Patch-PnP lr, a quarter of 2e-3),
``wide_w_rot_3_mask`` the same head reading the ground-truth coverage mask as a ninth channel (as
``model.mask_attention=concat`` reads the predicted one), and ``ratio`` is each variant's final
error over the reference's.
``--extra-train-frames`` adds a dataset's training-only frames (``data.extra_train_frames``).

Usage: ``python benchmarks/patch_pnp_head.py [--root data_cache/demo] [--objects teapot] [--steps 600]
[--size small] [--extra-train-frames 0]``
(render the data first, e.g. with ``make demo``; about 10 s per variant after loading the ROIs).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

import pppkit
from pppkit.data import PolarDataModule
from pppkit.losses import PoseLoss
from pppkit.metrics import rotation_error
from pppkit.pnp import PatchPnP
from pppkit.training.schedules import warmup_cosine

SIZES = Path(pppkit.__file__).parent / "conf/model/size"
KEYS = ("mask", "nocs", "normals", "coords2d", "extents", "R_allo", "site", "points", "sym_R")
WIDE = {"hidden": 128, "fc_dims": [512, 256], "num_groups": 32}
# name -> (PatchPnP kwargs over the small size's head, PoseLoss kwargs, AdamW lr)
VARIANTS: dict[str, tuple[dict[str, Any], dict[str, Any], float]] = {
    "reference": ({}, {}, 5e-4),
    "metric": ({"coordinates": "metric"}, {}, 5e-4),
    "lr_2e-3": ({}, {}, 2e-3),
    "metric_lr_2e-3": ({"coordinates": "metric"}, {}, 2e-3),
    "lr_1e-3": ({}, {}, 1e-3),
    "wide": (WIDE, {}, 5e-4),
    "two_convs": ({"num_convs": 2}, {}, 5e-4),
    "w_rot_3": ({}, {"w_rot": 3.0}, 5e-4),
    "w_rot_10": ({}, {"w_rot": 10.0}, 5e-4),
    "wide_w_rot_3": (WIDE, {"w_rot": 3.0}, 5e-4),
    "wide_w_rot_3_lr_2e-3": (WIDE, {"w_rot": 3.0}, 2e-3),
    "wider_w_rot_3": ({"hidden": 256, "fc_dims": [1024, 512], "num_groups": 32}, {"w_rot": 3.0}, 5e-4),
    "wide_w_rot_3_w_z_3": (WIDE, {"w_rot": 3.0, "w_z": 3.0}, 5e-4),
    "wide_w_rot_3_w_z_10": (WIDE, {"w_rot": 3.0, "w_z": 10.0}, 5e-4),
    "wide_w_rot_3_w_t_10": (WIDE, {"w_rot": 3.0, "w_center": 10.0, "w_z": 10.0}, 5e-4),
    "wide_w_rot_3_relz": (WIDE, {"w_rot": 3.0, "depth": "relative"}, 5e-4),
    "wide_w_rot_3_mask": (WIDE, {"w_rot": 3.0}, 5e-4),
}
#: variants whose head also reads the ground-truth coverage mask (``model.mask_attention=concat``)
MASK_INPUT = frozenset({"wide_w_rot_3_mask"})


def collect(loader: Any) -> dict[str, torch.Tensor]:
    """The ground-truth tensors of every batch of ``loader``, concatenated."""
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in KEYS}
    for batch in loader:
        for k in KEYS:
            parts[k].append(batch[k])
    return {k: torch.cat(v) for k, v in parts.items()}


def head_input(rois: Mapping[str, torch.Tensor], with_mask: bool = False) -> torch.Tensor:
    """Patch-PnP's input from ground truth: ``cat(NOCS, normals, coords2d)`` (B, 8, s, s), with the mask before coords2d (B, 9, s, s)."""
    maps = [rois["nocs"], rois["normals"], *([rois["mask"]] if with_mask else []), rois["coords2d"]]
    return torch.cat(maps, dim=1)


def depth_rel_err_median(pred_site: torch.Tensor, site: torch.Tensor) -> float:
    """Median of ``|δ̂z − δz| / δz = |t̂_z − t_z| / t_z``: the decoded depth's relative error, whatever the ROI's zoom."""
    return round(float(((pred_site[:, 2] - site[:, 2]).abs() / site[:, 2]).median()), 4)


def train_head(
    train: Mapping[str, torch.Tensor],
    held: Mapping[str, torch.Tensor],
    size: Mapping[str, Any],
    head_kwargs: Mapping[str, Any],
    loss_kwargs: Mapping[str, Any],
    lr: float,
    steps: int,
    seed: int,
    with_mask: bool = False,
) -> dict[str, Any]:
    """Train one head of ``size`` (a ``conf/model/size`` node); its held-out rotation error curve (every 200 steps) and final SITE error."""
    torch.manual_seed(seed)
    head = PatchPnP(in_channels=8 + with_mask, in_size=size["out_size"], **{**size["pnp"], **head_kwargs})
    loss_fn = PoseLoss(**loss_kwargs)
    opt = torch.optim.AdamW(head.parameters(), lr=lr, weight_decay=1e-2)
    sched = warmup_cosine(opt, steps, warmup_steps=50, min_factor=0.01)
    draw = torch.Generator().manual_seed(seed)
    n = train["nocs"].shape[0]
    curve: list[float] = []
    start = time.perf_counter()
    for step in range(steps):
        idx = torch.randint(0, n, (16,), generator=draw)
        b = {k: v[idx] for k, v in train.items()}
        out = head(head_input(b, with_mask), b["extents"])
        loss, _ = loss_fn(out.R_allo, b["R_allo"], out.site, b["site"], b["points"], b["extents"], b["sym_R"])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if (step + 1) % 200 == 0 or step + 1 == steps:
            head.eval()
            with torch.no_grad():
                pred = head(head_input(held, with_mask), held["extents"])
            head.train()
            curve.append(round(float(rotation_error(pred.R_allo, held["R_allo"], sym_R=held["sym_R"]).median()), 2))
    head.eval()
    with torch.no_grad():
        fitted = head(head_input(train, with_mask), train["extents"])
    return {
        "rot_median_deg": curve,
        "site_abs_err": [round(float(v), 4) for v in (pred.site - held["site"]).abs().mean(0)],
        "depth_rel_err_median": depth_rel_err_median(pred.site, held["site"]),
        # the same on the ROIs it trained on: how far the held-out error is a generalisation gap
        "depth_rel_err_median_train": depth_rel_err_median(fitted.site, train["site"]),
        "train_s": round(time.perf_counter() - start, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default="data_cache/demo")
    parser.add_argument("--objects", nargs="+", default=["teapot"])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--train-rois", type=int, default=1024)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--size", default="small", help="a conf/model/size entry: its ROI and head")
    parser.add_argument("--extra-train-frames", type=int, default=0, help="the dataset's training-only frames to add")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if not (SIZES / f"{args.size}.yaml").is_file():
        parser.error(f"--size {args.size!r}: no {SIZES / args.size}.yaml")
    size = OmegaConf.to_container(OmegaConf.load(SIZES / f"{args.size}.yaml"))
    dm = PolarDataModule(
        args.root,
        args.objects,
        roi={"in_size": size["in_size"], "out_size": size["out_size"], "zoom_scale": (0.9, 1.1), "zoom_shift": 0.1},
        batch_size=16,
        num_workers=0,
        pin_memory=False,
        val_fraction=0.05,
        extra_train_frames=args.extra_train_frames,
    )
    dm.setup("fit")
    rois = collect(dm.train_dataloader())
    if rois["nocs"].shape[0] <= args.train_rois:
        raise SystemExit(
            f"{args.root}: {rois['nocs'].shape[0]} training ROIs, need more than --train-rois {args.train_rois}"
        )
    val = collect(dm.val_dataloader())
    train = {k: v[: args.train_rois] for k, v in rois.items()}
    held = {k: torch.cat([v[args.train_rois :], val[k]]) for k, v in rois.items()}
    results: dict[str, Any] = {}
    for name in args.variants:
        head_kwargs, loss_kwargs, lr = VARIANTS[name]
        runs = [
            train_head(train, held, size, head_kwargs, loss_kwargs, lr, args.steps, seed, name in MASK_INPUT)
            for seed in args.seeds
        ]
        results[name] = {
            "head": head_kwargs,
            "loss": loss_kwargs,
            "lr": lr,
            "final_rot_median_deg": [r["rot_median_deg"][-1] for r in runs],
            "runs": runs,
        }
    ref = results.get("reference")
    for res in results.values():
        if ref is not None:
            res["ratio"] = round(sum(res["final_rot_median_deg"]) / sum(ref["final_rot_median_deg"]), 3)
    print(
        json.dumps(
            {
                "benchmark": "patch_pnp_head",
                "root": args.root,
                "objects": args.objects,
                "size": args.size,
                "extra_train_frames": args.extra_train_frames,
                "steps": args.steps,
                "batch": 16,
                "train_rois": args.train_rois,
                "held_out_rois": int(held["nocs"].shape[0]),
                "seeds": args.seeds,
                "threads": args.threads,
                "variants": results,
            }
        )
    )


if __name__ == "__main__":
    main()
