"""Polarisation of the simulator: the Stokes image of a shaded frame (:func:`pppkit.polar.polarisation_stokes`).

The background and the clutter are dielectrics of index ``SCENE_ETA`` with the Fresnel DOLPs;
the target has its own index (complex for metals), and a transparent target the DOLP traced
through it for its transmitted light. The target's DOLPs are evaluated on its bounding rectangle.
"""

from __future__ import annotations

import functools

import numpy as np
import torch
from torch import Tensor

from pppkit.polar import dolp_diffuse, dolp_specular, dolp_specular_complex, polarisation_stokes, view_directions

from .camera import Camera
from .materials import Material
from .scene import SCENE_ETA
from .shading import ShadedImage

__all__ = ["stokes_image"]


@functools.lru_cache(maxsize=8)
def _ray_image(camera: Camera) -> Tensor:
    """``(1, 3, H, W)`` float32 viewing rays of the camera (pppkit.polar.view_directions, cached)."""
    K = torch.from_numpy(camera.K).to(torch.float32)[None]
    return view_directions(K, camera.height, camera.width)


def _zenith(normals: Tensor, rays: Tensor) -> Tensor:
    """``(1, 1, h, w)`` viewing zenith of ``(1, 3, h, w)`` normals under ``(1, 3, h, w)`` rays."""
    return torch.arccos(torch.clamp(-(normals * rays).sum(1, keepdim=True), 0.0, 1.0))


def _scene_stokes(n_img: Tensor, v_img: Tensor, d_img: Tensor, s_img: Tensor) -> Tensor:
    """``(1, 3, 3, H, W)`` Stokes image of dielectrics of index ``SCENE_ETA`` everywhere."""
    H = n_img.shape[-2]
    # the forward model is per pixel: 8 horizontal strips stay in cache (identical result)
    rows = -(-H // 8)
    strip = lambda x, r: x[..., r : r + rows, :]  # noqa: E731
    return torch.cat(
        [
            polarisation_stokes(strip(n_img, r), strip(v_img, r), SCENE_ETA, strip(d_img, r), strip(s_img, r))
            for r in range(0, H, rows)
        ],
        dim=-2,
    )


def _target_dolps(
    zen: Tensor, material: Material, local: np.ndarray, transmitted_dolp: np.ndarray | None
) -> tuple[Tensor, Tensor]:
    """``(diffuse_dolp, specular_dolp)`` ``(1, 1, h, w)`` of the target's material at zenith ``zen``.

    ``local`` holds the flat ids in the ``h x w`` rectangle of the pixels that get a transparent
    target's ``transmitted_dolp`` instead of the diffuse one.
    """
    ior = material.render_ior
    if material.kind == "metal":
        spec_dolp = dolp_specular_complex(zen, ior.real, ior.imag)
    else:
        spec_dolp = dolp_specular(zen, ior.real)
    diff_dolp = dolp_diffuse(zen, max(ior.real, 1.0 + 1e-6))
    if material.kind == "transparent":
        shape = diff_dolp.shape
        diff_dolp = diff_dolp.reshape(-1).clone()
        diff_dolp[torch.from_numpy(local)] = torch.from_numpy(transmitted_dolp)
        diff_dolp = diff_dolp.view(shape)
    return diff_dolp, spec_dolp


def stokes_image(
    shaded: ShadedImage, visib: np.ndarray, material: Material, camera: Camera, dolp_maps: bool = False
) -> tuple[Tensor, dict[str, Tensor]]:
    """Stokes image of a shaded frame.

    Args:
        shaded: the frame's :class:`~pppkit.sim.shading.ShadedImage`.
        visib: ``(H * W,)`` bool visible target pixels.
        material: the target's material.
        camera: the camera.
        dolp_maps: also return the ``(1, 1, H, W)`` diffuse and specular DOLP maps used.

    Returns:
        ``(stokes (1, 3, 3, H, W), {"diffuse_dolp", "specular_dolp"} or {})``.
    """
    H, W = camera.height, camera.width
    to_img = lambda a: torch.from_numpy(a.reshape(-1, H, W))[None]  # noqa: E731
    n_img, v_img = to_img(shaded.normals), _ray_image(camera)
    d_img, s_img = to_img(shaded.diffuse), to_img(shaded.specular)
    stokes = _scene_stokes(n_img, v_img, d_img, s_img)
    maps = {}
    if dolp_maps:
        zen_full = _zenith(n_img, v_img)
        maps = {"diffuse_dolp": dolp_diffuse(zen_full, SCENE_ETA), "specular_dolp": dolp_specular(zen_full, SCENE_ETA)}
    pix = shaded.pix
    if len(pix) == 0:
        return stokes, maps
    ys, xs = pix // W, pix % W
    y0, y1, x0, x1 = int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1
    crop = lambda t: t[..., y0:y1, x0:x1]  # noqa: E731
    local = ((ys - y0) * (x1 - x0) + (xs - x0)).astype(np.int64)
    diff_dolp, spec_dolp = _target_dolps(_zenith(crop(n_img), crop(v_img)), material, local, shaded.transmitted_dolp)
    st_t = polarisation_stokes(
        crop(n_img),
        crop(v_img),
        SCENE_ETA,
        crop(d_img),
        crop(s_img),
        specular_dolp=spec_dolp,
        diffuse_dolp=diff_dolp,
    )
    sel = torch.from_numpy(visib.reshape(H, W)[y0:y1, x0:x1])
    stokes[..., y0:y1, x0:x1] = torch.where(sel, st_t, crop(stokes))
    for key, value in (("diffuse_dolp", diff_dolp), ("specular_dolp", spec_dolp)):
        if key in maps:
            maps[key][..., y0:y1, x0:x1] = torch.where(sel, value, crop(maps[key]))
    return stokes, maps
