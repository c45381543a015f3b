"""The transmitted-light DOLP model and the refractive-index fit of transparent bodies."""

import math

import numpy as np
import pytest
import torch
from torch.autograd import gradcheck

from pppkit.polar import (
    PolarPriors,
    dolp_diffuse,
    dolp_transmitted,
    estimate_refractive_index,
    render_polarisation,
    sphere_normals,
    view_directions,
)

K = torch.tensor([[[60.0, 0.0, 31.5], [0.0, 60.0, 31.5], [0.0, 0.0, 1.0]]], dtype=torch.float64)


def _fresnel_product_dolp(zenith: np.ndarray, eta: float, interfaces: int) -> np.ndarray:
    """(T_p^k − T_s^k) / (T_p^k + T_s^k) from the Fresnel amplitude coefficients and Snell's law."""
    ci = np.cos(zenith)
    ct = np.sqrt(1.0 - (np.sin(zenith) / eta) ** 2)
    t_s = 1.0 - ((ci - eta * ct) / (ci + eta * ct)) ** 2
    t_p = 1.0 - ((eta * ci - ct) / (eta * ci + ct)) ** 2
    return (t_p**interfaces - t_s**interfaces) / (t_p**interfaces + t_s**interfaces)


@pytest.mark.parametrize("eta", [1.33, 1.52, 2.4])
@pytest.mark.parametrize("interfaces", [1, 2, 4, 6])
def test_dolp_transmitted_is_the_product_of_fresnel_transmittances(eta, interfaces):
    zenith = np.linspace(0.0, math.pi / 2 - 1e-3, 200)
    expected = _fresnel_product_dolp(zenith, eta, interfaces)
    got = dolp_transmitted(torch.from_numpy(zenith), eta, interfaces).numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)


def test_one_interface_is_the_diffuse_dolp_and_more_interfaces_polarise_more():
    zenith = torch.linspace(0.05, 1.5, 50, dtype=torch.float64)
    torch.testing.assert_close(dolp_transmitted(zenith, 1.5, 1), dolp_diffuse(zenith, 1.5))
    two, four = dolp_transmitted(zenith, 1.5, 2), dolp_transmitted(zenith, 1.5, 4)
    assert bool((four > two).all()) and bool((two > dolp_diffuse(zenith, 1.5)).all())
    for bad in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match="interfaces"):
            dolp_transmitted(zenith, 1.5, bad)


def _glass(size: int = 64, shape: str = "sphere"):
    if shape == "sphere":
        return sphere_normals(size, size, K, center=(0.0, 0.0, 2.2), radius=1.0, dtype=torch.float64)
    rays = view_directions(K, size, size)
    n = torch.tensor([0.0, 0.8, -0.6], dtype=torch.float64).view(1, 3, 1, 1).expand(1, 3, size, size)
    return n.contiguous(), rays, torch.ones(1, 1, size, size, dtype=torch.bool)


def _measure_transmitted(scene, eta: float, interfaces: int, noise: float = 0.0, seed: int = 0):
    """DOLP and AOLP measured by PolarPriors on light transmitted through ``interfaces`` surfaces."""
    n, rays, mask = scene
    zenith = torch.acos((-(n * rays).sum(1, keepdim=True)).clamp(0.0, 1.0))
    light = mask.to(torch.float64).expand(1, 3, *mask.shape[-2:])
    rho = dolp_transmitted(zenith, eta, interfaces)
    quad = render_polarisation(n, rays, eta, light, torch.zeros_like(light), diffuse_dolp=rho)
    if noise:
        quad = quad + noise * torch.randn(quad.shape, generator=torch.Generator().manual_seed(seed), dtype=quad.dtype)
    out = PolarPriors(compile=False)(quad, eta=1.5)
    return out.dolp, out.aolp


@pytest.mark.parametrize("shape", ["sphere", "plane"])
@pytest.mark.parametrize(("eta", "interfaces"), [(1.33, 2), (1.52, 4), (1.9, 2)])
def test_recovers_eta_of_transmitted_light(shape, eta, interfaces):
    scene = _glass(shape=shape)
    n, rays, mask = scene
    rho, phi = _measure_transmitted(scene, eta, interfaces)
    for a in (None, phi):
        fit = estimate_refractive_index(rho, n, rays, mask, "transmitted", aolp=a, interfaces=interfaces)
        assert bool(fit.determined)
        assert abs(float(fit.eta) - eta) < 1e-6 and float(fit.residual) < 1e-6
    errs = []
    for seed in range(3):
        rho, phi = _measure_transmitted(scene, eta, interfaces, noise=0.004, seed=seed)
        fit = estimate_refractive_index(rho, n, rays, mask, "transmitted", aolp=phi, interfaces=interfaces)
        assert bool(fit.determined)
        errs.append(abs(float(fit.eta) - eta))
    assert max(errs) < 0.03


def test_the_number_of_interfaces_matters():
    """Light through four surfaces read with the single-interface (diffuse) model: a far too high η."""
    scene = _glass()
    n, rays, mask = scene
    rho, phi = _measure_transmitted(scene, 1.52, 4)
    diffuse = estimate_refractive_index(rho, n, rays, mask, "diffuse", aolp=phi, max_residual=1.0)
    two = estimate_refractive_index(rho, n, rays, mask, "transmitted", aolp=phi, max_residual=1.0)
    four = estimate_refractive_index(rho, n, rays, mask, "transmitted", aolp=phi, interfaces=4)
    assert abs(float(four.eta) - 1.52) < 1e-6
    for wrong in (diffuse, two):
        assert not bool(wrong.determined) or float(wrong.eta) > 1.7, wrong


def test_gradcheck_transmitted_float64():
    n, rays, mask = _glass(12)
    rho, phi = _measure_transmitted((n, rays, mask), 1.5, 4, noise=0.002, seed=1)

    def eta_of(rho, phi, n):
        fit = estimate_refractive_index(
            rho, n, rays, mask, "transmitted", aolp=phi, interfaces=4, delta=0.003, min_pixels=5
        )
        assert bool(fit.determined)
        return fit.eta

    inputs = tuple(x.clone().requires_grad_(True) for x in (rho, phi, n))
    assert gradcheck(eta_of, inputs, eps=1e-6, atol=1e-6, fast_mode=True)


def test_interfaces_belong_to_the_transmitted_model():
    n, rays, mask = _glass(8)
    rho = torch.zeros(1, 1, 8, 8, dtype=torch.float64)
    with pytest.raises(ValueError, match="interfaces"):
        estimate_refractive_index(rho, n, rays, mask, "diffuse", interfaces=2)
    with pytest.raises(ValueError, match="interfaces"):
        estimate_refractive_index(rho, n, rays, mask, "transmitted", interfaces=0)
