"""Exported PPP-Net (priors → pose in one graph) against eager PyTorch; prints one JSON line.

Exports :class:`pppkit.models.PoseGraph` of a randomly initialised network at a chosen size
(``model/size=tiny`` by default) to ONNX with the dynamo exporter, runs it in onnxruntime on the
CPU and reports, on the same example ROIs:

- ``max_abs_diff``: max abs difference of every output (mask logits, normals, NOCS, rot6d,
  R_allo, SITE, egocentric R and t) between onnxruntime and eager PyTorch (float32);
- ``ms_per_roi``: median latency per ROI of onnxruntime and of eager PyTorch (``torch.inference_mode``,
  the same :class:`PoseGraph`), both with ``--threads`` threads, at batch ``--batch``, and their ratio;
- ``export_s``: how long the export took.

Usage: ``python benchmarks/export.py [--size tiny|small|cpu|paper] [--batch 8] [--iters 20] [--threads 1]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch
from omegaconf import OmegaConf

from pppkit.apps.compose import compose
from pppkit.config import instantiate_config, plain
from pppkit.models import INPUT_NAMES, PoseGraph, example_inputs, export_onnx, max_abs_differences, onnx_session


def median_ms(fn: Callable[[], object], iters: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(iters):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="tiny", choices=["tiny", "small", "cpu", "paper"])
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--iters", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    # the graph is NCHW: time eager in the same layout
    cfg = compose("train", [f"model/size={args.size}", "model.channels_last=false"])
    net = instantiate_config(plain(OmegaConf.to_container(cfg.model, resolve=True))).eval()
    size = OmegaConf.to_container(cfg.model_size, resolve=True)
    inputs = example_inputs(net, batch=args.batch, seed=1)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = export_onnx(net, Path(tmp) / "pppnet.onnx")
        export_s = time.perf_counter() - t0
        session = onnx_session(path, threads=args.threads)
        feed = {k: v.numpy() for k, v in inputs.items()}
        outputs = session.run(None, feed)
        diffs = max_abs_differences(net, outputs, inputs)
        graph = PoseGraph(net).eval()
        ordered = tuple(inputs[k] for k in INPUT_NAMES)

        def eager() -> object:
            with torch.inference_mode():
                return graph(*ordered)

        ort_ms = median_ms(lambda: session.run(None, feed), args.iters) / args.batch
        eager_ms = median_ms(eager, args.iters) / args.batch
    print(
        json.dumps(
            {
                "benchmark": "export",
                "size": args.size,
                "model": {k: size[k] for k in ("encoder_depth", "in_size", "out_size", "decoder_width")},
                "batch": args.batch,
                "threads": args.threads,
                "iters": args.iters,
                "max_abs_diff": diffs,
                "ms_per_roi": {"onnxruntime": round(ort_ms, 3), "eager": round(eager_ms, 3)},
                "onnxruntime_speedup": round(eager_ms / ort_ms, 3),
                "export_s": round(export_s, 1),
                "torch": torch.__version__,
                "load_avg_1min": round(os.getloadavg()[0], 2),
            }
        )
    )


if __name__ == "__main__":
    main()
