"""Cost of the training guard (pppkit.training.finite.FiniteGuard) per step at the demo size; prints one JSON line.

A step is forward + ``PPPLitModule.compute_loss`` + backward + Adam step on one cached batch
(``--batch`` ROIs of the simulated ``can``, the demo's network: ResNet-18, ROI 64 -> 16). The
guard adds what it does in training: ``isfinite`` of the loss before the backward pass and the
gradients' total norm (one fused ``torch._foreach_norm``) before the optimiser step. The steps
with and without it are interleaved in one process (the machine is shared); medians.

Usage: ``python benchmarks/finite_guard.py [--steps 20] [--batch 16] [--threads 2]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torch.utils.data import DataLoader

import pppkit
from pppkit.data import DEFAULT_CAMERA, SimulatedPolarDataset
from pppkit.training.finite import grad_norm
from pppkit.training.module import PPPLitModule

CONF = Path(pppkit.__file__).parent / "conf"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    size = OmegaConf.merge(
        OmegaConf.load(CONF / "model/size/small.yaml"), OmegaConf.load(CONF / "experiment/demo.yaml").get("model", {})
    )
    model = {**OmegaConf.to_container(size), "priors": {"compile": False}}
    torch.manual_seed(0)
    module = PPPLitModule(model=model, objects=[])
    opt = torch.optim.Adam(module.parameters(), lr=1e-4)
    ds = SimulatedPolarDataset(
        ["can"], length=args.batch, seed=0, camera=DEFAULT_CAMERA.scaled(0.5),
        in_size=model["in_size"], out_size=model["out_size"],
    )  # fmt: skip
    batch = next(iter(DataLoader(ds, batch_size=args.batch)))

    def step(guard: bool) -> float:
        t0 = time.perf_counter()
        loss, _ = module.compute_loss(module(batch), batch)
        if guard and not bool(torch.isfinite(loss.detach())):
            raise FloatingPointError("non-finite loss")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if guard and not bool(torch.isfinite(grad_norm(module))):
            raise FloatingPointError("non-finite gradient")
        opt.step()
        return time.perf_counter() - t0

    step(False), step(True)  # warm-up
    times: dict[str, list[float]] = {"plain": [], "guarded": []}
    for _ in range(args.steps):
        times["plain"].append(step(False))
        times["guarded"].append(step(True))
    checks = []
    for _ in range(args.steps):  # the guard's work alone, on the last step's gradients
        t0 = time.perf_counter()
        bool(torch.isfinite(grad_norm(module)))
        checks.append(time.perf_counter() - t0)
    plain, guarded = statistics.median(times["plain"]), statistics.median(times["guarded"])
    print(
        json.dumps(
            {
                "benchmark": "finite_guard",
                "batch": args.batch,
                "threads": args.threads,
                "parameters": sum(p.numel() for p in module.parameters()),
                "step_ms_plain": round(plain * 1e3, 2),
                "step_ms_guarded": round(guarded * 1e3, 2),
                "ratio_guarded_vs_plain": round(guarded / plain, 4),
                "grad_check_ms": round(statistics.median(checks) * 1e3, 3),
                "grad_check_share_of_step": round(statistics.median(checks) / plain, 5),
            }
        )
    )


if __name__ == "__main__":
    main()
