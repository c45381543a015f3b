"""PPP-Net training throughput and accuracy parity on this CPU, every path against fp32 eager; prints one JSON line.

Four paths (five with ``--worker``), measured in the same process in interleaved blocks of steps (the machine is shared:
a figure from another run or another process is not comparable):

- ``fp32_eager``: the training step as it was: float32, NCHW weights, Adam (foreach), the
  dataset decoding every PNG each time (``cache_bytes=0``);
- ``default``: what the configs now train with: ``trainer/cpu.yaml``'s ``precision``
  (``bf16-mixed`` = bfloat16 autocast around forward and loss, as Lightning does), the composed
  model config's ``channels_last`` (``model/pppnet.yaml``), the demo's optimizer (``optim/adamw.yaml``), the
  data module's frame cache (``cache_bytes``, its default budget; PNGs decoded once) and its prefetching
  loader (``prefetch_batches``: the next batches prepared in a thread of this process);
- ``compiled``: the default path with the network and its losses compiled for training
  (:func:`pppkit.models.compile_for_training`); ``compile_s`` is the time its warm-up spent
  beyond its steady step time (inductor's on-disk cache, when warm from an earlier run, shortens it);
- ``compiled_bf16``: ``compiled`` under bfloat16 autocast (forward and loss, as Lightning's
  ``bf16-mixed`` does): whether the two together pay on this CPU (``native_bf16`` below;
  ``compile_bf16_s`` its compile time, as ``compile_s``);
- ``compiled_worker`` (``--worker``): ``compiled`` with a loader process instead of the thread: one
  persistent DataLoader worker (its own frame cache) prepares the next batches while the main process trains.

A step is forward + ``PPPLitModule.compute_loss`` (PoseLoss + GeometryLoss) + backward +
optimizer step, batch ``--batch``. Per size (``demo``: the full model of ``experiment=demo``,
ResNet-18 of width 32, ROI 64 -> 16, decoder width 64; ``demo32``: the same with 32x32 maps,
ROI 64 -> 32; ``cpu``: ``model/size=cpu``, ResNet-18, ROI 128 -> 32, width 128) it reports
samples/s with data loading included
(batches from a small dataset rendered into a temporary folder in the on-disk layout, read by
``PolarDataModule`` in the main process as the demo does, after one warm-up epoch) and excluded
(one cached batch), and each path's ratio to fp32 eager (``ratio``). Each path runs blocks of
``BLOCK`` steps in turn, the first ``SKIP`` of each untimed (batches a thread or a worker prefetched while
the other paths ran would flatter it), and the medians of the timed steps are reported. At the demo size it also times bfloat16 autocast on the
cached batch in NCHW and channels-last (``bf16_*``), and whether this CPU has bfloat16
instructions (``native_bf16``): without them bfloat16 is emulated and slower.

Accuracy parity (``--parity-steps``, 0 skips it): the demo size trained on the same batches (one
loader, each batch fed to every path) with AdamW lr 2e-3 in all, from ``--parity-seeds``
initialisations per path (the same ones for every path). Over 300 steps the optimisation amplifies
any change of the arithmetic (a summation order, bfloat16 rounding) as it would a change of the
initialisation, so one seed cannot tell a path's difference from that spread: each path's final loss
(the mean of its last 20 steps) is averaged over the seeds, ``loss_ratio`` is that mean over fp32
eager's, and ``within_5pct`` says whether it is within 5 %. The seeds' own spread is
``final_loss_sd``. Every path starts from the same weights for a seed, so the first step's loss
differs by the arithmetic alone (``first_step_loss_ratio``, per seed). The median rotation error
(allocentric, symmetry aware, degrees) is over ``--eval-rois`` held-out test ROIs, per seed.

Usage: ``python benchmarks/train.py [--steps 4] [--parity-steps 300] [--parity-seeds 3] [--sizes demo cpu] [--threads 2]``
(the parity run dominates: 4 paths x 3 seeds x 300 demo steps).
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import nullcontext
from functools import cache
from pathlib import Path
from typing import Any

import torch
from hydra.utils import get_class
from omegaconf import OmegaConf

import pppkit
from pppkit.apps.compose import compose
from pppkit.config import instantiate_config, plain
from pppkit.data import DEFAULT_CAMERA, PolarDataModule, write_dataset
from pppkit.metrics import rotation_error
from pppkit.models import compile_for_training, cpu_has_native_bf16
from pppkit.training.module import PPPLitModule

CONF = Path(pppkit.__file__).parent / "conf"

#: size name -> train-config overrides; the demo's network is the experiment's (its size and Patch-PnP width)
SIZES: dict[str, list[str]] = {
    "demo": ["experiment=demo"],
    "demo32": ["experiment=demo", "model/size=small32"],  # the demo's network with 32x32 maps (ROI 64 -> 32)
    "cpu": ["model/size=cpu"],
}
Batch = dict[str, Any]


@cache
def _composed(name: str) -> tuple[dict[str, Any], dict[str, Any]]:
    cfg = compose("train", SIZES[name])
    return plain(OmegaConf.to_container(cfg.model, resolve=True)), OmegaConf.to_container(cfg.model_size, resolve=True)


def model_config(name: str) -> dict[str, Any]:
    """The composed ``model`` node of a size of :data:`SIZES` (plain data, ``_target_`` included)."""
    return _composed(name)[0]


def size_figures(name: str) -> dict[str, Any]:
    """The ``model_size`` node of a size of :data:`SIZES` (depths, widths, ROI sides), for the JSON."""
    return _composed(name)[1]


def default_path() -> dict[str, Any]:
    """The default training settings, read from the configs training composes."""
    optim = OmegaConf.to_container(OmegaConf.load(CONF / "optim/adamw.yaml"))
    return {
        "precision": str(OmegaConf.load(CONF / "trainer/cpu.yaml").precision),
        "channels_last": bool(compose("train").model.channels_last),
        "optim": optim,
        "cache_bytes": inspect.signature(PolarDataModule).parameters["cache_bytes"].default,
        "prefetch_batches": inspect.signature(PolarDataModule).parameters["prefetch_batches"].default,
    }


def fp32_path() -> dict[str, Any]:
    return {
        "precision": "32-true",
        "channels_last": False,
        "optim": {"_target_": "torch.optim.Adam", "lr": 1e-4},
        "cache_bytes": 0,
        "prefetch_batches": 0,
    }


def paths(worker: bool = False) -> dict[str, dict[str, Any]]:
    """The measured paths' settings (``compile``: compile_for_training; ``workers``: DataLoader workers)."""
    default = default_path()
    compiled = {**default, "compile": True}
    out = {"fp32_eager": fp32_path(), "default": default, "compiled": compiled}
    out["compiled_bf16"] = {**compiled, "precision": "bf16-mixed"}
    if worker:
        out["compiled_worker"] = {**default, "compile": True, "workers": 1, "prefetch_batches": 0}
    return out


# steps per turn of a path, and untimed ones at its start: a prefetching thread holds up to 3 batches
# (2 queued, 1 waiting to be), a worker 2, all prepared while the other paths ran
BLOCK, SKIP = 7, 3


PARITY_OPTIM = {"_target_": "torch.optim.AdamW", "lr": 2e-3, "weight_decay": 1e-2}


def make_optimizer(params: Any, spec: Mapping[str, Any]) -> torch.optim.Optimizer:
    """The optimizer a ``conf/optim`` entry instantiates."""
    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in spec.items() if k != "_target_"}
    return get_class(spec["_target_"])(params, **kwargs)


class Trainer:
    """One model + optimizer trained with one path's settings (a Lightning training step without Lightning)."""

    def __init__(self, size: Mapping[str, Any], path: Mapping[str, Any], seed: int = 0) -> None:
        torch.manual_seed(seed)
        # eager priors in both paths: the compiled kernel's first call costs a minute on this CPU and is shared
        model = {**size, "channels_last": path["channels_last"], "priors": {**size["priors"], "compile": False}}
        self.module = PPPLitModule(model=instantiate_config(model), model_config=model, objects=[])
        if path.get("compile", False):
            compile_for_training(self.module.net, self.module.pose_loss, self.module.geometry_loss)
        self.opt = make_optimizer(self.module.parameters(), path["optim"])
        self.bf16 = path["precision"].startswith("bf16")
        self.losses: list[float] = []

    def step(self, batch: Batch) -> None:
        with torch.autocast("cpu", torch.bfloat16) if self.bf16 else nullcontext():
            loss, _ = self.module.compute_loss(self.module(batch), batch)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.losses.append(float(loss.detach()))

    @torch.no_grad()
    def rotation_errors(self, batches: list[Batch]) -> torch.Tensor:
        self.module.eval()
        errors = [rotation_error(self.module(b).R_allo.float(), b["R_allo"], sym_R=b["sym_R"]) for b in batches]
        self.module.train()
        return torch.cat(errors)


def forever(dm: PolarDataModule) -> Iterator[Batch]:
    while True:
        yield from dm.train_dataloader()


def data_module(
    root: str, size: Mapping[str, Any], batch: int, cache_bytes: int, workers: int = 0, prefetch: int = 0
) -> PolarDataModule:
    dm = PolarDataModule(
        root,
        ["can"],
        roi={"in_size": size["in_size"], "out_size": size["out_size"]},
        batch_size=batch,
        num_workers=workers,
        pin_memory=False,
        cache_bytes=cache_bytes,
        persistent_workers=workers > 0,
        prefetch_batches=prefetch,
    )
    dm.setup("fit")
    return dm


def interleaved(runs: dict[str, Callable[[], int]], rounds: int) -> dict[str, float]:
    """samples/s of each run, timed in blocks of BLOCK steps in turn so that the load hits all alike (median of the timed steps)."""
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, run in runs.items():
            for k in range(BLOCK):
                t0 = time.perf_counter()
                n = run()
                if k >= SKIP:
                    times[name].append((time.perf_counter() - t0) / n)
    return {name: round(1.0 / statistics.median(t), 3) for name, t in times.items()}


def with_ratios(speeds: dict[str, float]) -> dict[str, Any]:
    """samples/s per path and each path's ratio to fp32 eager (measured in the same run)."""
    ref = speeds["fp32_eager"]
    return {**speeds, "ratio": {p: round(v / ref, 3) for p, v in speeds.items() if p != "fp32_eager"}}


def throughput(
    root: str, name: str, size: Mapping[str, Any], batch: int, steps: int, warm_epochs: int, worker: bool
) -> dict[str, Any]:
    specs = paths(worker)
    trainers = {p: Trainer(size, spec) for p, spec in specs.items()}
    loaders = {
        p: forever(
            data_module(root, size, batch, spec["cache_bytes"], spec.get("workers", 0), spec["prefetch_batches"])
        )
        for p, spec in specs.items()
    }
    batches_per_epoch = len(data_module(root, size, batch, 0).train_dataloader())
    warm_s: dict[str, float] = {}
    for p, trainer in trainers.items():  # warm-up: allocator, oneDNN primitives, compilation, frame caches filled
        t0 = time.perf_counter()
        for _ in range(max(1, warm_epochs) * batches_per_epoch):
            trainer.step(next(loaders[p]))
        warm_s[p] = time.perf_counter() - t0
    warm_steps = max(1, warm_epochs) * batches_per_epoch

    def loaded(p: str) -> Callable[[], int]:
        def run() -> int:
            b = next(loaders[p])
            trainers[p].step(b)
            return b["quad"].shape[0]

        return run

    cached = next(loaders["fp32_eager"])

    def compute(trainer: Trainer) -> Callable[[], int]:
        return lambda: (trainer.step(cached), cached["quad"].shape[0])[1]

    with_loading = interleaved({p: loaded(p) for p in specs}, steps)
    # the worker changes nothing without loading: compute alone is timed for the other three
    without = interleaved({p: compute(t) for p, t in trainers.items() if p != "compiled_worker"}, steps)
    compiled_step_s = batch / without["compiled"]
    out: dict[str, Any] = {
        "config": size_figures(name),
        "with_loading": with_ratios(with_loading),
        "without_loading": with_ratios(without),
        "compile_s": round(warm_s["compiled"] - warm_steps * compiled_step_s, 1),
        "compile_bf16_s": round(warm_s["compiled_bf16"] - warm_steps * batch / without["compiled_bf16"], 1),
        "warmup_steps": warm_steps,
    }
    if name == "demo":
        bf16 = {
            f"bf16_{layout}": Trainer(
                size, {**fp32_path(), "precision": "bf16-mixed", "channels_last": layout == "channels_last"}
            )
            for layout in ("nchw", "channels_last")
        }
        for trainer in bf16.values():
            trainer.step(cached)
        bf16_speeds = interleaved({p: compute(t) for p, t in bf16.items()}, max(1, steps // 2))
        ref = without["fp32_eager"]
        out["without_loading"].update(bf16_speeds)
        out["without_loading"]["ratio"].update({p: round(v / ref, 3) for p, v in bf16_speeds.items()})
    return out


def parity(root: str, batch: int, steps: int, eval_rois: int, seeds: int) -> dict[str, Any]:
    size = model_config("demo")
    # the same optimizer in all: the parity of precision, layout and compilation only
    specs = {p: spec for p, spec in paths().items() if p != "compiled_worker"}  # the worker changes no value
    trainers = {
        (p, seed): Trainer(size, {**spec, "optim": PARITY_OPTIM}, seed=seed)
        for seed in range(seeds)
        for p, spec in specs.items()
    }
    loader = forever(data_module(root, size, batch, 0))
    for _ in range(steps):
        b = next(loader)
        for trainer in trainers.values():
            trainer.step(b)
    dm = data_module(root, size, batch, 0)
    dm.setup("test")
    held_out, n = [], 0
    for b in dm.test_dataloader():
        held_out.append(b)
        n += b["quad"].shape[0]
        if n >= eval_rois:
            break
    out: dict[str, Any] = {"steps": steps, "seeds": seeds, "optimizer": PARITY_OPTIM}
    for p in specs:
        finals = [statistics.fmean(trainers[p, seed].losses[-20:]) for seed in range(seeds)]
        errors = [float(trainers[p, seed].rotation_errors(held_out)[:eval_rois].median()) for seed in range(seeds)]
        out[p] = {
            "final_loss": [round(v, 5) for v in finals],
            "final_loss_mean": round(statistics.fmean(finals), 5),
            "final_loss_sd": round(statistics.stdev(finals), 5) if seeds > 1 else None,
            "re_median_deg": [round(v, 2) for v in errors],
        }
    ref = out["fp32_eager"]["final_loss_mean"]
    out["loss_ratio"] = {p: round(out[p]["final_loss_mean"] / ref, 4) for p in specs if p != "fp32_eager"}
    out["within_5pct"] = {p: abs(r - 1.0) <= 0.05 for p, r in out["loss_ratio"].items()}
    # the first step starts from the same weights in every path: its loss differs by the arithmetic alone
    out["first_step_loss_ratio"] = {
        p: [round(trainers[p, seed].losses[0] / trainers["fp32_eager", seed].losses[0], 5) for seed in range(seeds)]
        for p in specs
        if p != "fp32_eager"
    }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--steps", type=int, default=4, help="rounds per path and measurement: blocks of BLOCK steps, SKIP untimed"
    )
    parser.add_argument(
        "--warm-epochs", type=int, default=1, help="untimed epochs before timing (fills the frame cache)"
    )
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--frames", type=int, default=160, help="frames rendered (half are test frames)")
    parser.add_argument(
        "--sizes", nargs="*", default=list(SIZES), choices=list(SIZES), help="sizes timed (none: the parity run alone)"
    )
    parser.add_argument("--parity-steps", type=int, default=300, help="0 skips the accuracy-parity run")
    parser.add_argument(
        "--parity-seeds", type=int, default=3, help="initialisations per path in the parity run (the same batches)"
    )
    parser.add_argument("--eval-rois", type=int, default=64)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--worker", action="store_true", help="also time compiled_worker (one loader worker process)")
    args = parser.parse_args()
    if args.parity_seeds < 1:
        parser.error(f"--parity-seeds must be >= 1, got {args.parity_seeds}")
    torch.set_num_threads(args.threads)

    result: dict[str, Any] = {
        "benchmark": "train",
        "torch": torch.__version__,
        "threads": args.threads,
        "batch": args.batch,
        "native_bf16": cpu_has_native_bf16(),
        "default_path": {k: v for k, v in default_path().items() if k != "optim"},
        "default_optim": default_path()["optim"]["_target_"],
    }
    load = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as root:
        t0 = time.perf_counter()
        write_dataset(
            root,
            ["can"],
            num_frames=args.frames,
            camera=DEFAULT_CAMERA.scaled(0.5),
            train_fraction=0.5,
            seed=0,
            progress=False,
        )
        result["render_s"] = round(time.perf_counter() - t0, 1)
        for name in args.sizes:
            result[name] = throughput(
                root, name, model_config(name), args.batch, args.steps, args.warm_epochs, args.worker
            )
            load.append(os.getloadavg()[0])
        if args.parity_steps > 0:
            result["parity"] = parity(root, args.batch, args.parity_steps, args.eval_rois, args.parity_seeds)
            load.append(os.getloadavg()[0])
    result["load_1min"] = [round(x, 2) for x in load]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
