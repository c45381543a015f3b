"""Benchmark: ``pppkit.polar.demosaic`` of raw sensor frames against polanalyser's demosaicing.

Prints ONE JSON line: median wall-clock milliseconds over ``--runs`` calls (after warm-up) for one
full-resolution IMX250MYR/MZR frame (2448×2048, 12 bits in uint16), colour and mono, pppkit beside
``polanalyser.demosaicing`` on the same frame in the same process, and the ratio pppkit /
polanalyser. Usage: ``python benchmarks/demosaic.py [--runs 10] [--threads N] [--size 2048 2448]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from pppkit.polar import demosaic


def _median_ms(fn: Callable[[], object], runs: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--size", type=int, nargs=2, default=(2048, 2448), metavar=("H", "W"))
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    import polanalyser as pa

    h, w = args.size
    raw = np.random.default_rng(0).integers(0, 4096, size=(h, w)).astype(np.uint16)
    raw_t = torch.from_numpy(raw)[None]
    out = {"frame": [h, w], "dtype": "uint16", "bits": 12, "threads": torch.get_num_threads(), "runs": args.runs}
    for pattern, code in (("rgb", pa.COLOR_PolarRGB), ("mono", pa.COLOR_PolarMono)):
        ours = _median_ms(lambda: demosaic(raw_t, pattern, bits=12), args.runs)
        theirs = _median_ms(lambda: pa.demosaicing(raw, code), args.runs)
        out[pattern] = {
            "pppkit_ms": round(ours, 2),
            "polanalyser_ms": round(theirs, 2),
            "ratio": round(ours / theirs, 2),
        }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
