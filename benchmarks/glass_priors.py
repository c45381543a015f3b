"""Benchmark: the bottle's diffuse normal prior with the single-interface and the transmitted model.

Renders ``--frames`` frames of the zoo's bottle (thin-walled glass: the light seen through it
crosses four surfaces) with the simulator (default scenes and noise, ``--scale`` of the paper's
camera), computes PolarPriors from the rendered quadruplet with each pixel's viewing ray
(perspective), once with ``interfaces=1`` (the diffuse model of opaque objects) and once with
``interfaces=4`` (the transmitted model), and compares the diffuse normal prior ``n_d`` with the
ground-truth normals inside the visible mask (saturated pixels left out): the median zenith error
(the angle to the ray, what the DOLP determines) and the median normal error with the azimuth's
π ambiguity allowed (what the network is given), pooled over all pixels of all frames, plus the
share of pixels whose DOLP is above the diffuse model's maximum (read as a grazing 90°). The
bottle is rendered twice: as the zoo has it (refracted background + front reflection) and with
its front reflection off (``specular=0``: transmitted light only, the model's own case). No
training. Prints ONE JSON line.

Usage: ``python benchmarks/glass_priors.py [--frames 8] [--scale 0.5]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import torch

from pppkit.polar import PolarPriors, dolp_diffuse_max, rotate_to_optical_axis, saturated_pixels, view_directions
from pppkit.sim import DEFAULT_CAMERA, OBJECT_MATERIALS, PRIOR_INTERFACES, get_object, render_frame

MODELS = {"single_interface": 1, "transmitted": PRIOR_INTERFACES["bottle"]}


def _angle_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Degrees between unit vectors along dim 1 (atan2 form, accurate near 0)."""
    return torch.rad2deg(torch.atan2(torch.linalg.cross(a, b, dim=1).norm(dim=1), (a * b).sum(1)))


def _errors(pred: torch.Tensor, true: torch.Tensor, rays: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(zenith error, normal error with the azimuth flipped about the ray allowed), degrees, (B, H, W)."""
    p, t = rotate_to_optical_axis(pred, rays), rotate_to_optical_axis(true, rays)
    zen = lambda v: torch.rad2deg(torch.acos((-v[:, 2]).clamp(-1.0, 1.0)))  # noqa: E731
    flip = torch.tensor([-1.0, -1.0, 1.0], dtype=p.dtype).view(1, 3, 1, 1)
    return (zen(p) - zen(t)).abs(), torch.minimum(_angle_deg(p, t), _angle_deg(p * flip, t))


def measure(frames: int, scale: float, front_reflection: bool) -> dict[str, dict[str, float]]:
    material = OBJECT_MATERIALS["bottle"]
    if not front_reflection:
        material = dataclasses.replace(material, specular=0.0)
    bottle = get_object("bottle", material=material)
    camera = DEFAULT_CAMERA.scaled(scale)
    priors = PolarPriors(compile=False)
    errors: dict[str, tuple[list[torch.Tensor], list[torch.Tensor]]] = {m: ([], []) for m in MODELS}
    above_cap: list[torch.Tensor] = []
    for i in range(frames):
        f = render_frame(bottle, seed=(0, bottle.obj_id, i), camera=camera)
        quad = torch.from_numpy(f.quad)[None].double()
        h, w = f.mask_visib.shape
        rays = view_directions(torch.from_numpy(f.K)[None].double(), h, w)
        true = torch.from_numpy(f.normals)[None].double()
        sel = torch.from_numpy(f.mask_visib)[None] & ~saturated_pixels(quad)[:, 0]
        for name, k in MODELS.items():
            out = priors(quad, f.eta, rays, interfaces=torch.tensor([k]))
            zen, nrm = _errors(out.normals_diffuse, true, rays)
            errors[name][0].append(zen[sel])
            errors[name][1].append(nrm[sel])
        above_cap.append(out.dolp[:, 0][sel] > dolp_diffuse_max(f.eta))
    result: dict[str, dict[str, float]] = {}
    for name, (zen, nrm) in errors.items():
        z, n = torch.cat(zen), torch.cat(nrm)
        result[name] = {
            "zenith_median_deg": round(float(z.median()), 2),
            "normal_median_deg": round(float(n.median()), 2),
            "normal_mean_deg": round(float(n.mean()), 2),
            "pct_normal_under_22_5": round(100.0 * float((n < 22.5).double().mean()), 1),
        }
    result["pixels"] = int(torch.cat(errors["transmitted"][0]).numel())
    result["pct_dolp_above_diffuse_max"] = round(100.0 * float(torch.cat(above_cap).double().mean()), 1)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--scale", type=float, default=0.5, help="of the paper's 612x512 camera")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    result = {
        "benchmark": "glass_priors",
        "object": "bottle",
        "frames": args.frames,
        "scale": args.scale,
        "interfaces": MODELS,
        "zoo_bottle": measure(args.frames, args.scale, front_reflection=True),
        "transmitted_only": measure(args.frames, args.scale, front_reflection=False),
    }
    result["seconds"] = round(time.perf_counter() - t0, 1)
    result["load_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
