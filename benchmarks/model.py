"""PPP-Net model speed on this machine's CPU (synthetic inputs, no data loading); prints one JSON line.

The training throughput with data loading, fp32 eager against the default path, is
``benchmarks/train.py``.

Measures, for the paper configuration (ResNet-34, ROI 256 → 64, decoder width 256) and the reduced
CPU configuration (ResNet-18, 128 → 32, width 128) of the full model:

- training samples/s: forward + PoseLoss + GeometryLoss + backward + Adam step, batch 8 and 32;
- inference ROI/s in float32 (``torch.inference_mode``), batch 8 and 32;
- inference ROI/s of :meth:`PPPNet.infer` (bfloat16 autocast + channels-last) and its accuracy
  effect: max |Δ| of every output against the float32 forward on the same inputs;
- the share of each stage (priors, fusion + encoders, decoder + heads, Patch-PnP) of float32
  inference time at batch 8.

Timings are medians over ``--iters`` timed iterations after one warm-up (``--iters-b32`` for
batch 32, default 1: a paper-size batch-32 step takes minutes here); the machine is shared, so
they are noisy — the JSON says how many iterations each figure has. Batch-32 *training* of the
paper configuration peaks at about 10 GB resident (measured), a lot to take on a shared machine:
it runs only with ``--paper-b32-train``; otherwise the JSON records it as skipped.

Usage: ``python benchmarks/model.py [--iters 2] [--iters-b32 1] [--configs paper reduced] [--paper-b32-train]``
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import time
from collections.abc import Callable

import torch
from tqdm import tqdm

from pppkit.apps.compose import model_config
from pppkit.config import instantiate_config
from pppkit.geometry import coordinate_map
from pppkit.losses import GeometryLoss, PoseLoss
from pppkit.models import PPPNet

#: the full model (conf/model/pppnet.yaml) at two sizes; NCHW: the float32 reference layout of the timings
CONFIGS = {
    "paper": ["model/size=paper", "model.channels_last=false"],
    "reduced": ["model/size=cpu", "model.channels_last=false"],
}


def make_batch(B: int, S: int, s: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """A synthetic batch with the keys and shapes of docs/architecture.md (content does not affect timing)."""
    g = torch.Generator().manual_seed(seed)
    K_roi = (
        torch.tensor([[1.4 * S, 0.0, (S - 1) / 2], [0.0, 1.4 * S, (S - 1) / 2], [0.0, 0.0, 1.0]])
        .expand(B, 3, 3)
        .clone()
    )
    roi_center, roi_size = torch.full((B, 2), (S - 1) / 2), torch.full((B,), float(S))
    R = torch.linalg.qr(torch.randn(B, 3, 3, generator=g))[0]
    mask = (torch.rand(B, 1, s, s, generator=g) > 0.5).float()
    normals = torch.nn.functional.normalize(torch.randn(B, 3, s, s, generator=g), dim=1)
    return {
        "quad": torch.rand(B, 4, 3, S, S, generator=g),
        "eta": torch.full((B,), 1.5),
        "K_roi": K_roi,
        "coords2d": coordinate_map(roi_center, roi_size, s, (S, S)),
        "extents": torch.full((B, 3), 0.1),
        "mask": mask,
        "nocs": torch.rand(B, 3, s, s, generator=g) * mask,
        "normals": normals * mask,
        "R_allo": R * torch.linalg.det(R).sign()[:, None, None],
        "site": torch.tensor([0.0, 0.0, 1.0]).expand(B, 3),
        "points": (torch.rand(B, 500, 3, generator=g) - 0.5) * 0.1,
    }


def median_time(fn: Callable[[], object], iters: int, desc: str) -> float:
    fn()  # warm-up (allocator, oneDNN primitive caches)
    times = []
    for _ in tqdm(range(iters), desc=desc, leave=False):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def bench_training(cfg: dict, B: int, iters: int) -> dict:
    torch.manual_seed(0)
    net = instantiate_config(cfg).train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-4, fused=True)  # fused: the CPU-friendly Adam
    pose_loss, geo_loss = PoseLoss(), GeometryLoss()
    b = make_batch(B, cfg["in_size"], cfg["out_size"])

    def step() -> None:
        out = net(b)
        lp, _ = pose_loss(out.R_allo, b["R_allo"], out.site, b["site"], b["points"], b["extents"])
        lg, _ = geo_loss(out.mask_logits, out.nocs, out.normals, b["mask"], b["nocs"], b["normals"])
        opt.zero_grad(set_to_none=True)
        (lp + lg).backward()
        opt.step()

    t = median_time(step, iters, f"train B={B}")
    return {
        "samples_per_s": round(B / t, 3),
        "step_s": round(t, 3),
        "iters": iters,
        "peak_rss_gb_so_far": round(rss_gb(), 2),
    }


def bench_inference(net: PPPNet, B: int, iters: int, cfg: dict) -> dict:
    b = make_batch(B, cfg["in_size"], cfg["out_size"], seed=1)

    def fp32() -> None:
        with torch.inference_mode():
            net(b)

    t32 = median_time(fp32, iters, f"infer fp32 B={B}")
    with torch.inference_mode():
        ref = net(b)
    fast = net.infer(b, bf16=True)  # converts the weights to channels-last once (kept for the timing below)
    t16 = median_time(lambda: net.infer(b, bf16=True), iters, f"infer bf16 B={B}")
    net.to(memory_format=torch.contiguous_format)  # back to the float32 layout for the next measurement
    diff = {
        name: round(float((a - getattr(fast, name)).abs().max()), 5)
        for name, a in ref._asdict().items()
        if a is not None and name != "priors"  # the priors run in float32 on both paths
    }
    return {
        "fp32_roi_per_s": round(B / t32, 3),
        "bf16_channels_last_roi_per_s": round(B / t16, 3),
        "bf16_speedup": round(t32 / t16, 3),
        "bf16_max_abs_diff": diff,
        "iters": iters,
    }


def bench_stages(net: PPPNet, B: int, iters: int, cfg: dict) -> dict:
    b = make_batch(B, cfg["in_size"], cfg["out_size"], seed=2)
    times: dict[str, list[float]] = {"priors": [], "encoders": [], "decoder": [], "pnp": []}
    with torch.inference_mode():
        for i in tqdm(range(iters + 1), desc=f"stages B={B}", leave=False):
            t0 = time.perf_counter()
            priors = net.compute_priors(b["quad"], b["eta"], b["K_roi"])
            t1 = time.perf_counter()
            pyramids = net.encode(b["quad"], priors)
            t2 = time.perf_counter()
            maps = net.heads(net.decoder(pyramids))
            t3 = time.perf_counter()
            net.pnp(net.pnp_input(maps, b["coords2d"]), b["extents"])
            t4 = time.perf_counter()
            if i:  # first pass is the warm-up
                for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                    times[key].append(dt)
    med = {k: statistics.median(v) for k, v in times.items()}
    total = sum(med.values())
    return {
        "share": {k: round(v / total, 4) for k, v in med.items()},
        "ms_per_roi": {k: round(1e3 * v / B, 2) for k, v in med.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iters", type=int, default=2, help="timed iterations per measurement (median)")
    parser.add_argument("--iters-b32", type=int, default=1, help="timed iterations of batch >= 32 measurements")
    parser.add_argument("--paper-b32-train", action="store_true", help="also train the paper size at batch 32 (~10 GB)")
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--batches", nargs="+", type=int, default=[8, 32])
    args = parser.parse_args()

    result: dict = {
        "benchmark": "model",
        "device": "cpu",
        "cpu": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "model": "pppnet",
        "note": "medians; shared machine, timings noisy; bf16 accuracy measured on a randomly initialised network and random inputs",
    }
    for name in args.configs:
        cfg = model_config("pppnet", CONFIGS[name])
        with torch.device("meta"):
            params = sum(p.numel() for p in instantiate_config(cfg).parameters())
        sizes = {k: cfg[k] for k in ("in_size", "out_size")}
        entry: dict = {"config": CONFIGS[name], "sizes": sizes, "params": params, "train": {}, "inference": {}}
        for B in args.batches:
            if name == "paper" and B >= 32 and not args.paper_b32_train:
                entry["train"][f"b{B}"] = {
                    "skipped": "memory: ~10 GB peak RSS on a shared machine (--paper-b32-train runs it)"
                }
                continue
            entry["train"][f"b{B}"] = bench_training(cfg, B, args.iters_b32 if B >= 32 else args.iters)
        torch.manual_seed(0)
        net = instantiate_config(cfg).eval()
        for B in args.batches:
            entry["inference"][f"b{B}"] = bench_inference(net, B, args.iters_b32 if B >= 32 else args.iters, cfg)
        entry["stages_b8"] = bench_stages(net, 8, args.iters, cfg)
        result[name] = entry
    if "paper" in result and "reduced" in result:
        p, r = result["paper"], result["reduced"]
        result["ratio_reduced_over_paper_infer_b8"] = (
            round(r["inference"]["b8"]["fp32_roi_per_s"] / p["inference"]["b8"]["fp32_roi_per_s"], 3)
            if "b8" in p["inference"] and "b8" in r["inference"]
            else None
        )
    result["peak_rss_gb"] = round(rss_gb(), 2)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
