"""Example figures of the simulator (the images of ``docs/simulator.md``).

``python -m pppkit.sim.figures docs/images`` renders one frame per material class and writes,
per object, a strip of the ROI: the four polarised images (0/45/90/135 deg, gamma-encoded for
display), AOLP (hue), DOLP (colour map, 0..0.5), GT normals and GT NOCS.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import torch

from pppkit.polar import aolp, dolp, stokes_from_intensities

from .camera import DEFAULT_CAMERA, Camera
from .render import Frame, render_frame

__all__ = ["frame_panels", "save_material_figures"]

FIGURE_OBJECTS = {
    "diffuse": "cup",
    "glossy": "teapot",
    "metal": "fork",
    "coated_metal": "can",
    "transparent": "bottle",
}


def _roi(frame: Frame, size: int) -> tuple[slice, slice]:
    x, y, w, h = frame.bbox_visib
    side = int(1.5 * max(w, h))
    cx, cy = x + w // 2, y + h // 2
    H, W = frame.depth.shape
    side = min(side, H, W)
    x0 = int(np.clip(cx - side // 2, 0, W - side))
    y0 = int(np.clip(cy - side // 2, 0, H - side))
    return slice(y0, y0 + side), slice(x0, x0 + side)


def frame_panels(frame: Frame, size: int = 128) -> np.ndarray:
    """RGB uint8 strip ``(size, 8 * size, 3)``: I0, I45, I90, I135, AOLP, DOLP, normals, NOCS (ROI)."""
    quad = torch.from_numpy(frame.quad)[None]
    stokes = stokes_from_intensities(quad)
    lum = torch.tensor([0.2126, 0.7152, 0.0722]).view(1, 1, 3, 1, 1)
    st_lum = (stokes * lum).sum(2, keepdim=True)
    rho = dolp(st_lum)[0, 0].numpy()
    phi = aolp(st_lum)[0, 0].numpy()
    ys, xs = _roi(frame, size)
    gain = 1.0 / max(float(np.percentile(frame.quad[:, :, ys, xs], 99.5)), 1e-6)
    tiles = []
    for k in range(4):
        img = np.clip(frame.quad[k].transpose(1, 2, 0) * gain, 0, 1) ** (1 / 2.2)
        tiles.append(img)
    hsv = np.stack([phi / np.pi * 179.0, np.full_like(phi, 255.0), np.full_like(phi, 255.0)], -1).astype(np.uint8)
    tiles.append(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB) / 255.0)
    rho8 = (np.clip(rho / 0.5, 0, 1) * 255).astype(np.uint8)
    tiles.append(cv2.applyColorMap(rho8, cv2.COLORMAP_VIRIDIS)[..., ::-1] / 255.0)
    m = frame.mask_visib[..., None]
    tiles.append((frame.normals.transpose(1, 2, 0) * np.array([1, -1, -1]) + 1) / 2 * m)  # OpenGL-style colours
    tiles.append(frame.nocs.transpose(1, 2, 0) * m)
    out = [
        cv2.resize(
            np.ascontiguousarray(t[ys, xs]).astype(np.float32),
            (size, size),
            interpolation=cv2.INTER_AREA,
        )
        for t in tiles
    ]
    return (np.clip(np.concatenate(out, axis=1), 0, 1) * 255).astype(np.uint8)


def save_material_figures(
    out_dir: str | Path, seed: int = 2, size: int = 128, camera: Camera = DEFAULT_CAMERA
) -> list[Path]:
    """Render one frame per material class and write ``sim_<class>_<object>.png`` strips; return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for cls, name in FIGURE_OBJECTS.items():
        # the most visible of a few seeded views (thin cutlery seen edge-on shows little)
        frame = max(
            (render_frame(name, seed=seed + k, camera=camera) for k in range(4)),
            key=lambda f: f.px_count_visib,
        )
        path = out_dir / f"sim_{cls}_{name}.png"
        cv2.imwrite(
            str(path),
            frame_panels(frame, size)[..., ::-1],
            [cv2.IMWRITE_PNG_COMPRESSION, 9],
        )
        paths.append(path)
    frame = render_frame("bottle", seed=seed, camera=camera)
    full = np.clip(
        frame.quad.mean(0).transpose(1, 2, 0) / max(float(np.percentile(frame.quad, 99.5)), 1e-6),
        0,
        1,
    )
    full = cv2.resize(full ** (1 / 2.2), (306, 256), interpolation=cv2.INTER_AREA)
    path = out_dir / "sim_scene_bottle.png"
    cv2.imwrite(
        str(path),
        (full[..., ::-1] * 255).astype(np.uint8),
        [cv2.IMWRITE_PNG_COMPRESSION, 9],
    )
    paths.append(path)
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description="Write the simulator's example figures.")
    parser.add_argument("out_dir", nargs="?", default="docs/images")
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--size", type=int, default=128)
    args = parser.parse_args()
    for path in save_material_figures(args.out_dir, args.seed, args.size):
        print(path)


if __name__ == "__main__":
    main()
