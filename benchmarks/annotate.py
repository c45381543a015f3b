"""Ground-truth maps from meshes and poses (pppkit.data.annotate) beside the simulator, on the paper's 612x512 camera.

Prints one JSON line: frames/s of the simulator's ``render_frame`` (the reference: it casts the
same rays and also shades, polarises and adds noise), of ``annotate_frame`` (ray casting the
annotated objects, maps in memory) and of ``annotate_dataset`` (the same plus reading the image
size and writing the four PNG maps and a record per frame; its fixed start-up, loading the meshes,
is included and also given alone), their ratios to the reference, and the load. One process, one thread; medians over repeats; objects cycle through the zoo (one instance
per frame, and with ``--companion`` a second annotated object in front of each target).

Usage: python benchmarks/annotate.py [--frames 12] [--repeats 3] [--companion can]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=12, help="frames in all (cycling through the zoo)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--companion", default=None, help="a zoo name placed as an annotated occluder")
    args = parser.parse_args()
    torch.set_num_threads(1)

    from pppkit.data import annotate_dataset, annotate_frame, load_annotation_models, write_dataset
    from pppkit.io import load_scene_camera, load_scene_gt
    from pppkit.sim import OBJECT_NAMES, SceneConfig, render_frame

    names = OBJECT_NAMES
    per_object = max(1, -(-args.frames // len(names)))
    config = SceneConfig(companions=(args.companion,) if args.companion else ())
    tasks = [(names[i % len(names)], i // len(names)) for i in range(per_object * len(names))]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "sim"
        write_dataset(root, list(names), num_frames=per_object, seed=0, config=config, progress=False)
        frames = []
        for name, im_id in tasks:
            gt = load_scene_gt(root / name / "scene_gt.json")[im_id]
            frames.append((gt, load_scene_camera(root / name / "scene_camera.json")[im_id]["K"]))
        t0 = time.perf_counter()
        models = load_annotation_models(root / "models", {g["obj_id"] for gt, _ in frames for g in gt})
        load_s = time.perf_counter() - t0  # once per annotate_dataset call: meshes, Embree scenes, normals
        render_frame(names[0], seed=(0, 1, 0), config=config)  # warm-up (meshes, Embree scenes, imports)
        annotate_frame(models, frames[0][0], frames[0][1], (512, 612))

        render, single, dataset = [], [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            for name, im_id in tasks:
                render_frame(name, seed=(0, names.index(name) + 1, im_id), config=config)
            render.append(len(tasks) / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            for gt, K in frames:
                annotate_frame(models, gt, K, (512, 612))
            single.append(len(tasks) / (time.perf_counter() - t0))
            for name in names:  # forget the records: every frame is annotated again
                shutil.rmtree(root / name / ".annotate", ignore_errors=True)
            t0 = time.perf_counter()
            annotate_dataset(root, overwrite=True, progress=False)
            dataset.append(len(tasks) / (time.perf_counter() - t0))
        instances = sum(len(gt) for gt, _ in frames)

    ref = statistics.median(render)
    print(
        json.dumps(
            {
                "benchmark": "annotate",
                "image": [612, 512],
                "frames": len(tasks),
                "instances_per_frame": round(instances / len(tasks), 2),
                "repeats": args.repeats,
                "render_fps": round(ref, 3),
                "annotate_frame_fps": round(statistics.median(single), 3),
                "annotate_dataset_fps": round(statistics.median(dataset), 3),
                "annotate_frame_ratio_to_render": round(statistics.median(single) / ref, 2),
                "annotate_dataset_ratio_to_render": round(statistics.median(dataset) / ref, 2),
                "models_load_s": round(load_s, 3),
                "load_average_1min": round(os.getloadavg()[0], 2),
                "cpus": os.cpu_count(),
                "machine": platform.processor() or platform.machine(),
            }
        )
    )


if __name__ == "__main__":
    main()
