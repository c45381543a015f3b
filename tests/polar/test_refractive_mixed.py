"""The mixed diffuse + specular refractive-index model: a specular part of unknown strength per
pixel, the diffuse shading spanned by order-2 spherical harmonics of the normal."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.autograd import gradcheck

from pppkit.polar import PolarPriors, estimate_refractive_index, render_polarisation, sphere_normals
from pppkit.sim import fresnel_reflectance

K = torch.tensor([[[60.0, 0.0, 31.5], [0.0, 60.0, 31.5], [0.0, 0.0, 1.0]]], dtype=torch.float64)
SH = (0.8, 0.15, -0.3, -0.25, 0.05, 0.1, -0.05, 0.08, 0.04)  # a lit hemisphere: brighter towards -y, -z


def _shading(n: torch.Tensor) -> torch.Tensor:
    x, y, z = n.unbind(1)
    basis = torch.stack([torch.ones_like(x), x, y, z, x * y, y * z, x * z, x * x - y * y, 3 * z * z - 1], 1)
    return (basis * torch.tensor(SH, dtype=n.dtype).view(1, 9, 1, 1)).sum(1, keepdim=True).clamp_min(0.0)


def _sphere(size: int):
    return sphere_normals(size, size, K, center=(0.0, 0.0, 2.2), radius=1.0, dtype=torch.float64)


def _albedo(n: torch.Tensor, stripes: float) -> torch.Tensor:
    """(1, 3, H, W) coloured albedo, striped by ``1 ± stripes`` across the sphere."""
    albedo = torch.tensor([0.7, 0.5, 0.3], dtype=torch.float64).view(1, 3, 1, 1)
    return albedo * (1.0 + stripes * torch.sign(torch.sin(40.0 * n[:, 1:2])))


def _mixed_scene(eta: float, size: int = 64, specular_gain: float = 0.15, albedo_stripes: float = 0.0, seed: int = 0):
    """A sphere whose diffuse part is Fresnel-transmitted SH irradiance (a coloured albedo, optionally
    striped) and whose specular part is a non-smooth, per-pixel random share of it."""
    n, rays, mask = _sphere(size)
    cos_v = (-(n * rays).sum(1, keepdim=True)).clamp(0, 1)
    transmit = 1.0 - torch.from_numpy(fresnel_reflectance(cos_v.numpy(), eta))
    diffuse = transmit * _albedo(n, albedo_stripes) * _shading(n) * mask
    g = torch.Generator().manual_seed(seed)
    specular = specular_gain * torch.rand(1, 1, size, size, generator=g, dtype=torch.float64) ** 2 * mask
    quad = render_polarisation(n, rays, eta, diffuse, specular.expand(1, 3, size, size))
    priors = PolarPriors(compile=False)
    out = priors(quad, eta=1.5)
    return out.dolp, out.aolp, priors.luminance(out.intensity), n, rays, mask


@pytest.mark.parametrize("eta", [1.35, 1.5, 1.8])
def test_mixed_model_recovers_eta_where_the_diffuse_model_is_biased(eta):
    dolp, aolp, intensity, n, rays, mask = _mixed_scene(eta)
    fit = estimate_refractive_index(dolp, n, rays, mask, "mixed", aolp=aolp, intensity=intensity)
    assert bool(fit.determined) and abs(float(fit.eta) - eta) < 1e-6 and float(fit.residual) < 1e-6
    diffuse_only = estimate_refractive_index(dolp, n, rays, mask, "diffuse", aolp=aolp)
    assert not bool(diffuse_only.determined) or abs(float(diffuse_only.eta) - eta) > 0.05


def test_mixed_model_is_independent_of_the_intensity_scale_and_pools_images():
    a = _mixed_scene(1.5, seed=0)
    b = _mixed_scene(1.5, seed=1)
    fit = estimate_refractive_index(a[0], *a[3:], "mixed", aolp=a[1], intensity=a[2])
    scaled = estimate_refractive_index(a[0], *a[3:], "mixed", aolp=a[1], intensity=7.0 * a[2])
    torch.testing.assert_close(fit.eta, scaled.eta)
    both = [torch.cat([x, y]) for x, y in zip(a, b)]
    pooled = estimate_refractive_index(
        both[0], *both[3:], "mixed", aolp=both[1], intensity=both[2], groups=torch.tensor([0, 0])
    )
    assert pooled.eta.shape == (1,) and abs(float(pooled.eta) - 1.5) < 1e-6


def test_mixed_model_flags_a_textured_albedo_as_not_described():
    dolp, aolp, intensity, n, rays, mask = _mixed_scene(1.5, albedo_stripes=0.6)
    fit = estimate_refractive_index(dolp, n, rays, mask, "mixed", aolp=aolp, intensity=intensity)
    assert float(fit.residual) > 0.005  # the SH span cannot follow the stripes
    assert not bool(fit.determined) or abs(float(fit.eta) - 1.5) > 1e-3


@pytest.mark.parametrize("eta", [1.35, 1.5])
def test_the_albedo_map_lets_the_mixed_model_recover_eta_on_a_textured_object(eta):
    dolp, aolp, intensity, n, rays, mask = _mixed_scene(eta, albedo_stripes=0.6)
    albedo = PolarPriors(compile=False).luminance(_albedo(n, 0.6))
    for scale in (1.0, 3.0):  # relative: any scale
        fit = estimate_refractive_index(
            dolp, n, rays, mask, "mixed", aolp=aolp, intensity=intensity, albedo=scale * albedo
        )
        assert bool(fit.determined) and abs(float(fit.eta) - eta) < 1e-6 and float(fit.residual) < 1e-6


def test_pixels_without_albedo_are_left_out_and_bad_albedo_is_refused():
    dolp, aolp, intensity, n, rays, mask = _mixed_scene(1.5, size=32)
    albedo = torch.ones_like(intensity)
    full = estimate_refractive_index(dolp, n, rays, mask, "mixed", aolp=aolp, intensity=intensity, albedo=albedo)
    half = albedo.clone()
    half[..., :16] = 0.0
    part = estimate_refractive_index(dolp, n, rays, mask, "mixed", aolp=aolp, intensity=intensity, albedo=half)
    assert 0 < int(part.num_informative) < int(full.num_informative)
    assert abs(float(part.eta) - 1.5) < 1e-6
    with pytest.raises(ValueError, match="albedo"):
        estimate_refractive_index(dolp, n, rays, mask, "diffuse", aolp=aolp, albedo=albedo)
    with pytest.raises(ValueError, match="albedo"):
        estimate_refractive_index(dolp, n, rays, mask, "mixed", aolp=aolp, intensity=intensity, albedo=albedo[..., :4])


def test_mixed_model_needs_aolp_and_intensity_and_only_it_takes_intensity():
    dolp, aolp, intensity, n, rays, mask = _mixed_scene(1.5, size=8)
    with pytest.raises(ValueError, match="intensity"):
        estimate_refractive_index(dolp, n, rays, mask, "mixed", aolp=aolp)
    with pytest.raises(ValueError, match="aolp"):
        estimate_refractive_index(dolp, n, rays, mask, "mixed", intensity=intensity)
    with pytest.raises(ValueError, match="intensity"):
        estimate_refractive_index(dolp, n, rays, mask, "diffuse", aolp=aolp, intensity=intensity)
    with pytest.raises(ValueError, match="intensity"):
        estimate_refractive_index(dolp, n, rays, mask, "mixed", aolp=aolp, intensity=intensity[..., :4])


def test_mixed_model_gradcheck_float64():
    dolp, aolp, intensity, n, rays, mask = _mixed_scene(1.6, size=24)
    rng = np.random.default_rng(3)
    dolp = (dolp + 0.002 * torch.from_numpy(rng.standard_normal(dolp.shape))).clamp_min(0)

    albedo = 1.0 + 0.1 * torch.from_numpy(rng.random(intensity.shape))

    def eta_of(rho, phi, s0, a, normals):
        fit = estimate_refractive_index(
            rho, normals, rays, mask, "mixed", aolp=phi, intensity=s0, albedo=a, delta=0.01, min_pixels=5
        )
        assert bool(fit.determined)
        return fit.eta

    inputs = tuple(x.clone().requires_grad_(True) for x in (dolp, aolp, intensity, albedo, n))
    assert gradcheck(eta_of, inputs, eps=1e-6, atol=1e-5, fast_mode=True)
