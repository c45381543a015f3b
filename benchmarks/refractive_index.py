"""Benchmark: refractive index recovered from simulated frames, against the η the priors use.

Per zoo object, renders ``--frames`` frames with the simulator (default noise and materials,
``--scale`` of the paper's camera), measures DOLP/AOLP with PolarPriors and fits η with
estimate_refractive_index from the ground-truth normals, saturated pixels left out: one fit per
object over all its frames (``groups``) and the median of the per-frame fits. The plastic and
ceramic (cup, teapot) use the mixed diffuse + specular model (and, for comparison, the
single-reflection diffuse one); the striped cup gets its albedo map, the texture rendered at the
ground-truth pose like the normals (and, for comparison, the fit without it). The glass bottle
uses the transmitted model with four interfaces (a thin-walled hollow vessel; the
single-interface diffuse model beside it), metals (can, fork, knife) the specular one. The cup,
the teapot and the bottle are rendered a second time with their specular lobe (the bottle: its
front reflection) off, which separates the estimator's accuracy from the bias of mixed reflection.

With ``--checkpoint`` (a pppkit-train checkpoint), the frames of the checkpoint's objects are
rendered as its data were (``--camera-scale``, ``--rotation``, new seeds) and η is fitted
from the network's predicted normals and mask on its output grid (the ROI quadruplet pooled to it);
then the poses with the estimated and the true η are compared (ADD(-S) recall at 0.1 d). A textured
object's albedo map is pooled to the output grid the same way (``albedo=``).

Prints ONE JSON line. Usage:
``python benchmarks/refractive_index.py [--frames 4] [--scale 0.5] [--checkpoint PATH]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import time

import numpy as np
import torch

from pppkit.polar import PolarPriors, estimate_refractive_index, saturated_pixels, view_directions
from pppkit.sim import DEFAULT_CAMERA, OBJECT_NAMES, SceneConfig, get_object, render_frame

KIND = {"diffuse": "mixed", "transparent": "transmitted", "metal": "specular"}
INTERFACES = 4  # the zoo's transparent object is a thin-walled hollow bottle: two walls, four surfaces


def _model_options(kind: str) -> dict[str, int]:
    """The keyword arguments of estimate_refractive_index that a model kind needs beyond the data."""
    return {"interfaces": INTERFACES} if kind == "transmitted" else {}


def _fit_frames(frames, kind: str, with_albedo: bool = False) -> dict[str, float | int | bool | None]:
    """Pooled and per-frame fits from GT normals (saturated pixels out; the mixed model with the
    rendered albedo map when ``with_albedo``; the transmitted one with INTERFACES); ms per frame
    of the fit and of PolarPriors."""
    priors = PolarPriors(compile=False)
    dolps, aolps, lums, albedos, normals, rays, masks, t_priors = [], [], [], [], [], [], [], []
    for f in frames:
        quad = torch.from_numpy(f.quad)[None].double()
        t0 = time.perf_counter()
        out = priors(quad, eta=f.eta)
        t_priors.append(time.perf_counter() - t0)
        h, w = f.mask_visib.shape
        dolps.append(out.dolp)
        aolps.append(out.aolp)
        lums.append(priors.luminance(out.intensity))
        if with_albedo:
            albedos.append(priors.luminance(torch.from_numpy(f.components["albedo"])[None].double()))
        normals.append(torch.from_numpy(f.normals)[None].double())
        rays.append(view_directions(torch.from_numpy(f.K)[None].double(), h, w))
        masks.append(torch.from_numpy(f.mask_visib)[None] & ~saturated_pixels(quad)[:, 0])
    cat = lambda xs: torch.cat(xs, 0)  # noqa: E731
    args = (cat(dolps), cat(normals), cat(rays), cat(masks), kind)
    measured = {"aolp": cat(aolps)} | ({"intensity": cat(lums)} if kind == "mixed" else {})
    measured |= {"albedo": cat(albedos)} if with_albedo else {}
    model = _model_options(kind)
    one_group = torch.zeros(len(frames), dtype=torch.long)
    t0 = time.perf_counter()
    per = estimate_refractive_index(*args, **measured, **model)
    t_fit = (time.perf_counter() - t0) / len(frames)
    pooled = estimate_refractive_index(*args, **measured, **model, groups=one_group)
    good = per.eta[per.determined].tolist()
    if kind != "mixed":  # the DOLP magnitude without the AOLP projection (the mixed model needs the AOLP)
        magnitude = _num(estimate_refractive_index(*args, **model, groups=one_group).eta[0])
    return {
        "eta_pooled": _num(pooled.eta[0]),
        "std_pooled": _num(pooled.std[0]),
        "residual_pooled": _num(pooled.residual[0]),
        "determined_pooled": bool(pooled.determined[0]),
        "eta_median_per_frame": round(statistics.median(good), 4) if good else None,
        "frames_determined": len(good),
        "pixels": int(pooled.num_informative[0]),
        "saturated_fraction": round(
            1.0 - sum(int(m.sum()) for m in masks) / sum(int(f.mask_visib.sum()) for f in frames), 4
        ),
        "fit_ms_per_frame": round(t_fit * 1e3, 1),
        "priors_ms_per_frame": round(statistics.median(t_priors) * 1e3, 1),
    } | ({} if kind == "mixed" else {"eta_pooled_dolp_only": magnitude})


def _num(x: torch.Tensor) -> float | None:
    v = float(x)
    return None if math.isnan(v) else round(v, 4) if math.isfinite(v) else None


def _delta(fit: dict, eta: float) -> float | None:
    return None if fit["eta_pooled"] is None else round(fit["eta_pooled"] - eta, 4)


def _checkpoint_part(path: str, frames: int, camera_scale: float, rotation: str) -> dict:
    """η from the network's normals (Predictor.refractive_index_inputs) and the pose accuracy with
    estimated vs true η, per checkpoint object."""
    from pppkit.inference.checkpoint import load_checkpoint
    from pppkit.inference.predictor import Predictor

    ckpt = load_checkpoint(path)
    camera = DEFAULT_CAMERA.scaled(camera_scale)
    config = SceneConfig(rotation=rotation)
    out: dict[str, dict] = {}
    for info in ckpt["hyper_parameters"]["objects"]:
        obj = get_object(info["name"])
        predictor = Predictor(ckpt)
        rendered = [
            render_frame(obj, seed=(777, obj.obj_id, i), camera=camera, config=config, return_components=True)
            for i in range(frames)
        ]
        rendered = [f for f in rendered if f.px_count_visib > 0]
        kind = KIND[obj.material.kind]
        textured = kind == "mixed" and obj.material.texture is not None
        inputs = [
            predictor.refractive_index_inputs(
                f.quad, f.K, [f.bbox_visib], [obj.obj_id], albedo=f.components["albedo"] if textured else None
            )
            for f in rendered
        ]
        poses_true = [predictor(f.quad, f.K, [f.bbox_visib], [obj.obj_id]).poses["patch"] for f in rendered]
        names = [k for k in inputs[0] if kind == "mixed" or k != "intensity"]
        fit = estimate_refractive_index(
            **{k: torch.cat([x[k] for x in inputs]) for k in names},
            kind=kind,
            **_model_options(kind),
            groups=torch.zeros(len(rendered), dtype=torch.long),
        )
        entry = {
            "frames": len(rendered),
            "eta_true": obj.eta,
            "eta_from_gt_normals": _fit_frames(rendered, kind, with_albedo=textured)["eta_pooled"],
            "eta_from_pred_normals": _num(fit.eta[0]),
            "std": _num(fit.std[0]),
            "residual": _num(fit.residual[0]),
            "pixels": int(fit.num_informative[0]),
            "determined": bool(fit.determined[0]),
        }
        if bool(fit.determined[0]):
            predictor.objects[obj.obj_id]["eta"] = float(fit.eta[0])  # the second pass
            poses_est = [predictor(f.quad, f.K, [f.bbox_visib], [obj.obj_id]).poses["patch"] for f in rendered]
            entry["add_recall_0.1d"] = {
                "true_eta": _recall(poses_true, rendered, obj),
                "estimated_eta": _recall(poses_est, rendered, obj),
            }
        out[obj.name] = entry
    return out


def _recall(poses, frames, obj) -> float:
    """ADD(-S) recall at 0.1 d of one pose per frame."""
    from pppkit.metrics import add, add_s

    metric = add_s if obj.symmetric else add
    pts = torch.from_numpy(obj.points).float()[None]
    hits = [
        float(metric(p.R, p.t, torch.from_numpy(f.R).float()[None], torch.from_numpy(f.t).float()[None], pts)[0])
        < 0.1 * obj.diameter
        for p, f in zip(poses, frames)
    ]
    return round(sum(hits) / len(hits), 4)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=4, help="frames per object")
    parser.add_argument("--scale", type=float, default=0.5, help="camera scale (1 = the paper's 612x512 camera)")
    parser.add_argument("--objects", nargs="*", default=list(OBJECT_NAMES))
    parser.add_argument(
        "--checkpoint", default=None, help="pppkit-train checkpoint: also fit from its predicted normals"
    )
    parser.add_argument("--checkpoint-frames", type=int, default=16)
    parser.add_argument("--camera-scale", type=float, default=0.5, help="camera scale of the checkpoint's data")
    parser.add_argument("--rotation", default="upright", help="pose sampling of the checkpoint's data")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    camera = DEFAULT_CAMERA.scaled(args.scale)
    _fit_frames([render_frame("teapot", seed=0, camera=DEFAULT_CAMERA.scaled(0.1))], "diffuse")  # warm-up

    result: dict = {"bench": "refractive_index", "frames": args.frames, "camera_scale": args.scale, "objects": {}}
    for name in args.objects:
        obj = get_object(name)
        kind = KIND[obj.material.kind]
        frames = [
            render_frame(obj, seed=(0, obj.obj_id, i), camera=camera, return_components=True)
            for i in range(args.frames)
        ]
        textured = kind == "mixed" and obj.material.texture is not None
        entry = {"kind": obj.material.kind, "model": kind, "albedo_map": textured, "eta_priors": obj.eta}
        entry |= _fit_frames(frames, kind, with_albedo=textured)
        entry["delta_eta"] = _delta(entry, obj.eta)
        compare = {"diffuse_model": "diffuse"} | ({"without_albedo_map": "mixed"} if textured else {})
        for key, other in compare.items() if kind in ("mixed", "transmitted") else ():  # other models, same frames
            single = _fit_frames(frames, other)
            entry[key] = {k: single[k] for k in ("eta_pooled", "residual_pooled", "eta_median_per_frame")}
            entry[key]["delta_eta"] = _delta(single, obj.eta)
        if obj.material.kind == "metal":
            entry["render_ior"] = [obj.material.render_ior.real, obj.material.render_ior.imag]
        if obj.material.kind != "metal":  # the same frames with the specular lobe (front reflection) off
            matte = dataclasses.replace(obj, material=dataclasses.replace(obj.material, specular=0.0))
            fit = _fit_frames(
                [render_frame(matte, seed=(0, obj.obj_id, i), camera=camera) for i in range(args.frames)],
                "transmitted" if kind == "transmitted" else "diffuse",
            )
            entry["specular_off"] = {
                k: fit[k]
                for k in (
                    "eta_pooled",
                    "std_pooled",
                    "residual_pooled",
                    "determined_pooled",
                    "eta_median_per_frame",
                    "eta_pooled_dolp_only",
                )
            }
            entry["specular_off"]["delta_eta"] = _delta(fit, obj.eta)
        result["objects"][name] = entry
    if args.checkpoint:
        result["checkpoint"] = args.checkpoint
        result["from_predicted_normals"] = _checkpoint_part(
            args.checkpoint, args.checkpoint_frames, args.camera_scale, args.rotation
        )
    print(json.dumps(result))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
