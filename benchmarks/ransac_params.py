"""RANSAC-PnP's thresholds chosen on the validation split of trained checkpoints, scored on their test split; prints one JSON line.

The classical baseline reads the correspondences of the cells whose predicted mask exceeds
``mask_threshold`` and counts a correspondence an inlier within ``reproj_threshold`` pixels
(``conf/pnp/patch.yaml``). Both were set for 16 x 16 maps and {0, 1} mask targets; a mask head
trained on coverage targets predicts each cell's covered fraction, and a cell of a 32 x 32 map is
a quarter of the area. This benchmark runs each checkpoint's network once on its validation and
test ROIs (the data and ROI of its training run, as ``pppkit-eval`` reads them), solves
RANSAC-PnP for every setting of the grid on the validation ROIs of all checkpoints together,
chooses the setting with the highest ADD(-S)@0.1d there, and reports the test ADD(-S)@0.1d of the
configured setting (``default``) and of the chosen one on every checkpoint. The test split never
takes part in the choice.

``--methods`` (the refit solver: ``epnp``, ``sqpnp``, ``iterative``) and ``--usac`` (``none`` for
classic RANSAC, or an OpenCV USAC variant such as ``magsac``) add the solver to the grid; by
default the grid keeps the configured one.

Usage: ``python benchmarks/ransac_params.py CKPT [CKPT ...] [--mask-thresholds 0.2 0.3 0.4 0.5]
[--reproj-thresholds 2 3 6 10] [--methods epnp sqpnp] [--usac none magsac] [--threads 2]`` (the
network's pass over the test ROIs dominates: about 25 ms per ROI at the demo size on 2 cores).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf, open_dict

from pppkit.apps.data import build_datamodule
from pppkit.apps.evaluate import data_config_from_run, evaluation_roi
from pppkit.inference.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.metrics import PoseEstimates, PoseEvaluator, PoseTargets
from pppkit.pnp import PNP_METHODS, USAC_METHODS, dense_ransac_pnp

Predictions = list[tuple[torch.Tensor, torch.Tensor, dict[str, Any]]]
#: batch keys RANSAC-PnP (its inputs) and the scoring (PoseTargets) read
KEEP = "extents K roi_center roi_size obj_id R t points diameter symmetric sym_R sym_t".split()


def default_ransac() -> dict[str, Any]:
    """The RANSAC-PnP settings evaluation uses (``conf/pnp/patch.yaml``'s ``ransac`` node)."""
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        return OmegaConf.to_container(compose("eval", ["ckpt=unused"]).pnp.ransac, resolve=True)


def check_checkpoints(parser: argparse.ArgumentParser, paths: Sequence[str]) -> None:
    """Exit through ``parser`` naming the first of ``paths`` that is not a file."""
    for path in paths:
        if not Path(path).is_file():
            parser.error(f"checkpoint not found: {path}")


def checkpoint_data(path: str) -> tuple[torch.nn.Module, Any]:
    """The checkpoint's network (eval mode) and its run's data module, validation and test set up (the data and ROI ``pppkit-eval`` reads)."""
    overrides = [f"ckpt={path}"]
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        cfg = compose("eval", overrides)
    ckpt = load_checkpoint(path)
    net = net_from_checkpoint(ckpt, [], source=path).eval()
    with open_dict(cfg):
        cfg.data = data_config_from_run(cfg, overrides, ckpt)
        cfg.data.roi = evaluation_roi(ckpt, net, cfg, overrides)
    dm = build_datamodule(cfg.data, 0)
    dm.setup("validate")
    dm.setup("test")
    return net, dm


@torch.no_grad()
def predictions(path: str) -> dict[str, Predictions]:
    """The checkpoint's predicted NOCS and mask probabilities with the batch keys RANSAC-PnP and scoring need, per split."""
    net, dm = checkpoint_data(path)
    out: dict[str, Predictions] = {}
    for split, loader in (("val", dm.val_dataloader()), ("test", dm.test_dataloader())):
        out[split] = []
        for batch in loader:
            maps = net.maps(batch)
            out[split].append((maps.nocs, torch.sigmoid(maps.mask_logits), {k: batch[k] for k in KEEP}))
    return out


def add_s_recall(preds: Sequence[Predictions], settings: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """ADD(-S)@0.1d (%) and ROI count of RANSAC-PnP with each setting, over all ROIs of ``preds`` (failures count as misses)."""
    evaluator = PoseEvaluator(methods=tuple(settings), bop_errors=False)
    for name, kwargs in settings.items():
        for nocs, mask, batch in itertools.chain.from_iterable(preds):
            result = dense_ransac_pnp(
                nocs, mask, batch["extents"], batch["K"], batch["roi_center"], batch["roi_size"], **kwargs
            )
            evaluator.update(name, PoseEstimates.from_result(result), PoseTargets.from_batch(batch))
    methods = evaluator.compute()["methods"]
    return {
        name: {"add_s@0.1d": round(100 * methods[name]["mean"]["add_s@0.1d"], 1), "rois": methods[name]["mean"]["n"]}
        for name in settings
    }


#: the settings the grid varies, as the JSON line reports the configured and the chosen one
CHOSEN_KEYS = ("mask_threshold", "reproj_threshold", "method", "usac")


def setting_name(mask: float, reproj: float, method: str, usac: str | None, by_method: bool, by_usac: bool) -> str:
    """A grid setting's key: its thresholds, and its solver and estimator where the grid varies them."""
    name = f"mask{mask}_reproj{reproj}"
    if by_method:
        name += f"_{method}"
    if by_usac:
        name += f"_{usac or 'ransac'}"
    return name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="pppkit-train checkpoints (best.ckpt)")
    parser.add_argument("--mask-thresholds", type=float, nargs="+", default=[0.2, 0.3, 0.4, 0.5])
    parser.add_argument("--reproj-thresholds", type=float, nargs="+", default=[2.0, 3.0, 6.0, 10.0])
    parser.add_argument(
        "--methods",
        nargs="+",
        default=None,
        choices=sorted(PNP_METHODS),
        help="refit solvers (default: the configured)",
    )
    parser.add_argument(
        "--usac",
        nargs="+",
        default=None,
        choices=["none", *sorted(USAC_METHODS)],
        help="robust estimators: none (classic RANSAC) or USAC variants (default: the configured)",
    )
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    check_checkpoints(parser, args.checkpoints)

    default = default_ransac()
    methods = args.methods or [default["method"]]
    usacs = [None if u == "none" else u for u in args.usac] if args.usac else [default["usac"]]
    grid = {
        setting_name(m, r, method, usac, len(methods) > 1, len(usacs) > 1): {
            **default,
            "mask_threshold": m,
            "reproj_threshold": r,
            "method": method,
            "usac": usac,
        }
        for m, r, method, usac in itertools.product(args.mask_thresholds, args.reproj_thresholds, methods, usacs)
    }
    preds = {path: predictions(path) for path in args.checkpoints}
    val = add_s_recall([p["val"] for p in preds.values()], grid)
    chosen = max(grid, key=lambda name: val[name]["add_s@0.1d"])
    both = {"default": default, "chosen": grid[chosen]}
    test = {path: add_s_recall([p["test"]], both) for path, p in preds.items()}
    pooled = add_s_recall([p["test"] for p in preds.values()], both)
    print(
        json.dumps(
            {
                "benchmark": "ransac_params",
                "default": {k: default[k] for k in CHOSEN_KEYS},
                "chosen": {k: grid[chosen][k] for k in CHOSEN_KEYS},
                "val": val,
                "test": {os.path.relpath(path): figures for path, figures in test.items()},
                "test_pooled": pooled,
            }
        )
    )


if __name__ == "__main__":
    main()
