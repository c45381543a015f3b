"""Simulator throughput: full 612x512 frames (one object, every output, polarisation, noise).

Prints one JSON line: frames/s in this process (the reference), with 2 worker processes
(rendering only), and write_dataset with 2 workers (rendering + PNG writing), the ratios to the
reference, and the CPU seconds per frame. Medians over repeats. Objects cycle through the zoo.

write_dataset is timed at 1 and at ``--write-frames`` frames per object: the difference gives its
steady rate (without the fixed start-up: worker start, mesh export, merging the JSON files) and
the two together the estimated time for a 1,000-frame dataset.

Usage: python benchmarks/render.py [--frames 24] [--repeats 3] [--workers 2] [--write-frames 10]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import statistics
import tempfile
import time

import torch


def _render(task: tuple[str, int]) -> int:
    from pppkit.sim import render_frame

    frame = render_frame(task[0], seed=(0, 0, task[1]))
    return int(frame.px_count_visib)  # a small result: the frame itself stays in the worker


def _init() -> None:
    torch.set_num_threads(1)
    from pppkit.sim import OBJECT_NAMES, get_object

    for name in OBJECT_NAMES:  # build meshes / Embree scenes before timing
        _ = get_object(name).intersector


def _cpu_steal() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs from /proc/stat (Linux), None elsewhere."""
    try:
        fields = [int(v) for v in open("/proc/stat").readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    return fields[7], sum(fields)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write-frames", type=int, default=10)
    args = parser.parse_args()

    from pppkit.data import write_dataset
    from pppkit.sim import OBJECT_NAMES

    steal0 = _cpu_steal()
    _init()
    tasks = [(OBJECT_NAMES[i % len(OBJECT_NAMES)], i) for i in range(args.frames)]
    for task in tasks[: len(OBJECT_NAMES)]:  # warm-up (caches, lazy imports, every object)
        _render(task)

    single, cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for task in tasks:
            _render(task)
        single.append(args.frames / (time.perf_counter() - t0))
        cpu.append((time.process_time() - c0) / args.frames)

    ctx = mp.get_context("fork")
    parallel = []
    with ctx.Pool(args.workers, initializer=_init) as pool:
        pool.map(_render, tasks[: len(OBJECT_NAMES)])  # warm the workers
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            pool.map(_render, tasks, chunksize=1)
            parallel.append(args.frames / (time.perf_counter() - t0))

    def write_seconds(per_object: int) -> float:
        with tempfile.TemporaryDirectory() as root:
            t0 = time.perf_counter()
            write_dataset(root, OBJECT_NAMES, num_frames=per_object, workers=args.workers, progress=False)
            return time.perf_counter() - t0

    n_obj, big = len(OBJECT_NAMES), max(2, args.write_frames)
    start = statistics.median(write_seconds(1) for _ in range(args.repeats))
    full = statistics.median(write_seconds(big) for _ in range(args.repeats))
    write_fps = (big - 1) * n_obj / (full - start)

    steal1 = _cpu_steal()
    steal = None  # share of CPU time the hypervisor gave to other guests: > 0.05 makes figures low
    if steal0 and steal1 and steal1[1] > steal0[1]:
        steal = round((steal1[0] - steal0[0]) / (steal1[1] - steal0[1]), 3)
    ref = statistics.median(single)
    out = {
        "benchmark": "render",
        "image": [612, 512],
        "frames": args.frames,
        "repeats": args.repeats,
        "fps_single": round(ref, 3),
        f"fps_{args.workers}_workers": round(statistics.median(parallel), 3),
        f"speedup_{args.workers}_workers": round(statistics.median(parallel) / ref, 3),
        f"write_dataset_fps_{args.workers}_workers": round(write_fps, 3),
        "write_ratio_to_single": round(write_fps / ref, 3),
        "write_dataset_startup_s": round(max(0.0, start - n_obj / write_fps), 2),  # noise can push it below 0
        "write_dataset_1000_frames_s": round(start + (1000 - n_obj) / write_fps, 1),
        "cpu_s_per_frame_single": round(statistics.median(cpu), 4),
        "target_fps_2_workers": 10.0,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpu_steal_fraction": steal,
        "cpus": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
