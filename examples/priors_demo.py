"""Priors demo: render an analytic sphere with the forward model, recover the physical priors.

The left half of the sphere reflects diffusely, the right half specularly (η = 1.5), seen by a
pinhole camera with a 60° field of view. PolarPriors (with the per-pixel viewing rays) turns the
rendered quadruplet back into AOLP, DOLP and the three normal maps; the script prints the angular
errors of n_d (diffuse half) and of the better of n_s1 / n_s2 (specular half) against the true
normals, without and with sensor noise, and writes outputs/priors_demo/priors.png.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from pppkit.polar import (
    PolarPriors,
    render_polarisation,
    rotate_to_optical_axis,
    sphere_normals,
)

SIZE = 256
ETA = 1.5
OUT = Path("outputs/priors_demo")


def angular_error_deg(pred: torch.Tensor, true: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
    """Angle between normals, up to the π azimuth ambiguity about each pixel's ray."""
    p, t = rotate_to_optical_axis(pred, rays), rotate_to_optical_axis(true, rays)
    flip = torch.tensor([-1.0, -1.0, 1.0], dtype=p.dtype).view(1, 3, 1, 1)

    def angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:  # atan2 form: accurate near 0 in float32
        return torch.atan2(torch.linalg.cross(a, b, dim=1).norm(dim=1), (a * b).sum(1))

    return torch.rad2deg(torch.minimum(angle(p, t), angle(p * flip, t)))[0]


def main() -> None:
    f = (SIZE / 2) / math.tan(math.radians(30))
    K = torch.tensor([[[f, 0.0, (SIZE - 1) / 2], [0.0, f, (SIZE - 1) / 2], [0.0, 0.0, 1.0]]])
    normals, rays, mask = sphere_normals(SIZE, SIZE, K, center=(0.0, 0.0, 3.0), radius=1.4)
    # a little shading so the images look like something; radiance is what the forward model needs
    shade = (0.3 + 0.7 * (-normals[:, 2:]).clamp(min=0)) * mask
    left = torch.zeros_like(shade, dtype=torch.bool)
    left[..., : SIZE // 2] = True
    colour = torch.tensor([0.9, 0.6, 0.3]).view(1, 3, 1, 1)
    diffuse = shade * colour * left
    specular = shade * colour * ~left
    quad = render_polarisation(normals, rays, ETA, diffuse, specular)

    priors = PolarPriors()
    zenith = torch.rad2deg(torch.acos((-(normals * rays).sum(1)).clamp(-1, 1)))[0]
    valid = mask[0, 0] & (zenith > 5) & (zenith < 85)
    print(f"sphere {SIZE}x{SIZE}, 60° FoV, eta = {ETA}; pixels with zenith in (5°, 85°): {int(valid.sum())}")
    print(f"{'input':<22}{'half':<10}{'prior':<14}{'median °':>10}{'p95 °':>10}{'max °':>10}")
    generator = torch.Generator().manual_seed(0)
    for label, noise in (("noiseless", 0.0), ("noise σ = 0.2 %", 0.002)):
        noisy = quad + noise * quad.amax() * torch.randn(quad.shape, generator=generator)
        out = priors(noisy.clamp(min=0), ETA, rays)
        err_d = angular_error_deg(out.normals_diffuse, normals, rays)
        err_s = torch.minimum(
            angular_error_deg(out.normals_specular1, normals, rays),
            angular_error_deg(out.normals_specular2, normals, rays),
        )
        for half, sel, err, name in (
            ("diffuse", left[0, 0], err_d, "n_d"),
            ("specular", ~left[0, 0], err_s, "best n_s1/2"),
        ):
            e = err[valid & sel]
            print(f"{label:<22}{half:<10}{name:<14}{e.median():>10.4f}{e.quantile(0.95):>10.4f}{e.max():>10.4f}")
        if noise == 0.0:
            clean = out

    OUT.mkdir(parents=True, exist_ok=True)
    m = mask[0, 0].numpy()
    panels = [
        ("AOLP [rad]", np.where(m, clean.aolp[0, 0].numpy(), np.nan), "hsv"),
        ("DOLP", np.where(m, clean.dolp[0, 0].numpy(), np.nan), "viridis"),
        ("n_d", clean.normals_diffuse, None),
        ("n_s1 (below Brewster)", clean.normals_specular1, None),
        ("n_s2 (above Brewster)", clean.normals_specular2, None),
    ]
    fig, axes = plt.subplots(1, 5, figsize=(20, 4.4))
    for ax, (title, data, cmap) in zip(axes, panels):
        if cmap is None:  # normals as RGB: (n + 1) / 2, background black
            data = ((data[0].permute(1, 2, 0) + 1) / 2 * mask[0, 0, ..., None]).clamp(0, 1).numpy()
            ax.imshow(data)
        else:
            fig.colorbar(ax.imshow(data, cmap=cmap), ax=ax, fraction=0.046)
        ax.set_title(title)
        ax.axis("off")
    fig.suptitle(f"PolarPriors on a rendered sphere (left diffuse, right specular, η = {ETA}, 60° FoV)")
    fig.tight_layout()
    path = OUT / "priors.png"
    fig.savefig(path, dpi=90)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
