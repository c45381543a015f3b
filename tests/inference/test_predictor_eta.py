"""Predictor.refractive_index_inputs: the first pass of a two-pass η estimate, on the output grid."""

from __future__ import annotations

from functools import cache
from typing import Any

import pytest
import torch

from pppkit.apps.compose import model_config
from pppkit.config import instantiate_config
from pppkit.inference.predictor import Predictor
from pppkit.polar import estimate_refractive_index, render_polarisation, sphere_normals

CENTER, RADIUS = (0.1, -0.05, 2.0), 0.5


@cache
def _model() -> dict[str, Any]:
    return model_config("pppnet", ["model/size=tiny"])  # ResNet-18, ROI 64 -> 16, decoder 32; composed once


def _predictor() -> Predictor:
    torch.manual_seed(0)
    net = instantiate_config(_model())
    ckpt = {
        "hyper_parameters": {"model": _model(), "objects": [{"obj_id": 1, "eta": 1.5, "extents": [1.0, 1.0, 1.0]}]},
        "state_dict": {f"net.{k}": v for k, v in net.state_dict().items()},
    }
    return Predictor(ckpt)


def _sphere_normals_on(rays: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Normals and hit mask of the test sphere along given unit rays (N, 3, s, s)."""
    c = torch.tensor(CENTER, dtype=rays.dtype).view(1, 3, 1, 1)
    b = (rays * c).sum(1, keepdim=True)
    disc = b * b - ((c * c).sum() - RADIUS**2)
    depth = b - disc.clamp(min=0).sqrt()
    return (rays * depth - c) / RADIUS, disc > 0


def test_inputs_on_the_output_grid_recover_eta_of_a_rendered_sphere():
    K = torch.tensor([[[300.0, 0.0, 95.5], [0.0, 300.0, 79.5], [0.0, 0.0, 1.0]]])
    n, rays, mask = sphere_normals(160, 192, K, center=CENTER, radius=RADIUS)
    light = mask.float().expand(1, 3, 160, 192)
    quad = render_polarisation(n, rays, 1.6, light, torch.zeros_like(light))[0]  # (4, 3, H, W)
    ys, xs = torch.nonzero(mask[0, 0], as_tuple=True)
    box = [[float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1), float(ys.max() - ys.min() + 1)]]
    predictor = _predictor()
    inputs = predictor.refractive_index_inputs(quad, K[0], box, [1])
    assert {k: tuple(v.shape) for k, v in inputs.items()} == {
        "dolp": (1, 1, 16, 16),
        "aolp": (1, 1, 16, 16),
        "intensity": (1, 1, 16, 16),
        "normals": (1, 3, 16, 16),
        "view_dirs": (1, 3, 16, 16),
        "mask": (1, 1, 16, 16),
    }
    # grey light of 1 on the sphere: S0 / 2 = 0.5, the luminance of (0.5, 0.5, 0.5), away from the silhouette
    normals, hit = _sphere_normals_on(inputs["view_dirs"])
    inner = hit & torch.nn.functional.max_pool2d((~hit).float(), 3, 1, 1).eq(0)
    torch.testing.assert_close(inputs["intensity"][inner], torch.full_like(inputs["intensity"][inner], 0.5))
    pred = predictor(quad, K[0], box, [1])
    torch.testing.assert_close(inputs["normals"], pred.output.normals)
    torch.testing.assert_close(inputs["mask"], pred.output.mask_logits > 0)
    # the sphere's true normals along the output grid's rays: the rays and the pooled DOLP must line up
    fit = estimate_refractive_index(
        inputs["dolp"], normals, inputs["view_dirs"], inner, aolp=inputs["aolp"], min_pixels=10
    )
    # a quarter-pixel shift of the rays gives a residual of 0.006; averaging the Stokes vectors of
    # each 4x4 block of a curved surface biases η by about 0.013
    assert bool(fit.determined) and float(fit.residual) < 0.002 and abs(float(fit.eta) - 1.6) < 0.02, fit


def test_cells_with_a_saturated_roi_pixel_leave_the_mask():
    K = torch.tensor([[[300.0, 0.0, 95.5], [0.0, 300.0, 79.5], [0.0, 0.0, 1.0]]])
    n, rays, mask = sphere_normals(160, 192, K, center=CENTER, radius=RADIUS)
    light = mask.float().expand(1, 3, 160, 192)
    quad = render_polarisation(n, rays, 1.6, light, torch.zeros_like(light))[0]
    ys, xs = torch.nonzero(mask[0, 0], as_tuple=True)
    box = [[float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1), float(ys.max() - ys.min() + 1)]]
    predictor = _predictor()
    left = quad.clone()
    left[..., : int(xs.float().mean())] = 1.0  # the image left of the ROI's centre clipped
    for image, expect in ((quad, "all"), (left, "right"), (torch.ones_like(quad), "none")):
        got = predictor.refractive_index_inputs(image, K[0], box, [1])["mask"][0, 0]
        net = predictor(image, K[0], box, [1]).output.mask_logits[0, 0] > 0
        assert not bool((got & ~net).any())  # only ever removes cells
        if expect == "all":
            assert torch.equal(got, net)
        elif expect == "none":  # every cell that samples the image (the ROI reaches past the image)
            assert not bool(got[4:12, 2:12].any())
        else:  # the clipped left half of the ROI is out (rows inside the image), the right half stays
            assert not bool(got[4:12, :7].any()) and torch.equal(got[:, 9:], net[:, 9:])


def test_an_albedo_map_comes_back_on_the_output_grid_as_luminance():
    K = torch.tensor([[[300.0, 0.0, 95.5], [0.0, 300.0, 79.5], [0.0, 0.0, 1.0]]])
    n, rays, mask = sphere_normals(160, 192, K, center=CENTER, radius=RADIUS)
    light = mask.float().expand(1, 3, 160, 192)
    quad = render_polarisation(n, rays, 1.6, light, torch.zeros_like(light))[0]
    box = [[70.0, 50.0, 60.0, 60.0]]  # its ROI (1.5 x the box) lies inside the image
    predictor = _predictor()
    assert "albedo" not in predictor.refractive_index_inputs(quad, K[0], box, [1])
    colour = torch.tensor([0.2, 0.4, 0.6]).view(3, 1, 1).expand(3, 160, 192)
    left = torch.where(torch.arange(192) < 100, 1.0, 3.0).expand(160, 192)  # 1 left of x = 100, 3 right
    got = predictor.refractive_index_inputs(quad, K[0], box, [1], albedo=colour)["albedo"]
    lum = 0.2126 * 0.2 + 0.7152 * 0.4 + 0.0722 * 0.6  # Rec. 709, the priors' luminance
    torch.testing.assert_close(got, torch.full((1, 1, 16, 16), lum))
    half = predictor.refractive_index_inputs(quad, K[0], box, [1], albedo=left)["albedo"][0, 0]
    assert bool((half[:, :3] == 1.0).all()) and bool((half[:, -3:] == 3.0).all())
    inputs = predictor.refractive_index_inputs(quad, K[0], box, [1], albedo=left)
    fit = estimate_refractive_index(**inputs, kind="mixed", min_pixels=1)  # the mixed model takes them all
    assert fit.eta.shape == (1,)
    with pytest.raises(ValueError, match="albedo"):
        predictor.refractive_index_inputs(quad, K[0], box, [1], albedo=left[:, :100])
