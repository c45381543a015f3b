"""PolarPriors with the transmitted model: the diffuse branch of light seen through k interfaces."""

import math

import pytest
import torch
from torch.autograd import gradcheck

from pppkit.polar import (
    PolarPriors,
    dolp_transmitted,
    render_polarisation,
    sphere_normals,
    zenith_from_dolp_diffuse,
    zenith_from_dolp_transmitted,
)

K = torch.tensor([[[70.0, 0.0, 31.5], [0.0, 70.0, 31.5], [0.0, 0.0, 1.0]]], dtype=torch.float64)


@pytest.mark.parametrize("eta", [1.33, 1.52, 2.4])
@pytest.mark.parametrize("interfaces", [1, 2, 4, 6])
def test_zenith_from_dolp_transmitted_inverts_dolp_transmitted(eta, interfaces):
    zenith = torch.linspace(0.0, math.pi / 2, 400, dtype=torch.float64)
    back = zenith_from_dolp_transmitted(dolp_transmitted(zenith, eta, interfaces), eta, interfaces)
    torch.testing.assert_close(back, zenith, atol=2e-6, rtol=0)  # the inverse is steep at 90° and 0°
    inner = (zenith > 0.05) & (zenith < 1.5)
    torch.testing.assert_close(back[inner], zenith[inner], atol=1e-9, rtol=0)


def test_one_interface_is_the_diffuse_inverse_and_dolp_near_one_is_handled():
    rho = torch.linspace(0.0, 1.0, 101, dtype=torch.float64)
    assert torch.equal(zenith_from_dolp_transmitted(rho, 1.5, 1), zenith_from_dolp_diffuse(rho, 1.5))
    # above the largest DOLP of k interfaces (at 90°), up to ρ = 1: 90°, finite gradients
    top = float(dolp_transmitted(torch.tensor(math.pi / 2, dtype=torch.float64), 1.52, 4))
    high = torch.tensor([top, 0.5 * (top + 1.0), 1.0 - 1e-12, 1.0], dtype=torch.float64, requires_grad=True)
    for dtype in (torch.float64, torch.float32):
        z = zenith_from_dolp_transmitted(high.to(dtype), 1.52, 4)
        torch.testing.assert_close(z, torch.full_like(z, math.pi / 2), atol=1e-6, rtol=0)
    zenith_from_dolp_transmitted(high, 1.52, 4).sum().backward()
    assert torch.isfinite(high.grad).all()
    # so many interfaces that the largest DOLP rounds to 1 in float32: still finite gradients
    many = torch.tensor([0.3, 1.0], requires_grad=True)
    zenith_from_dolp_transmitted(many, 1.52, 40).sum().backward()
    assert torch.isfinite(many.grad).all(), many.grad
    assert torch.isnan(zenith_from_dolp_transmitted(torch.tensor([float("nan")]), 1.5, 4)).all()
    for bad in (0, 2.0, True):
        with pytest.raises(ValueError, match="interfaces"):
            zenith_from_dolp_transmitted(rho, 1.5, bad)


def _vessel(batch: int = 1, size: int = 64):
    """A glass sphere filling a perspective view, seen through 4 interfaces (sample 0 of a batch of 2: diffuse)."""
    n, d, mask = sphere_normals(size, size, K, center=(0.0, 0.0, 2.2), radius=1.0, dtype=torch.float64)
    zenith = torch.acos((-(n * d).sum(1, keepdim=True)).clamp(0.0, 1.0))
    rho = torch.cat([dolp_transmitted(zenith, 1.52, k) for k in ((4,) if batch == 1 else (1, 4))])
    n, d = n.expand(batch, -1, -1, -1), d.expand(batch, -1, -1, -1)
    light = mask.to(torch.float64).expand(batch, 3, size, size)
    quad = render_polarisation(n, d, 1.52, light, torch.zeros_like(light), diffuse_dolp=rho)
    sel = mask[0, 0] & (zenith[0, 0] > math.radians(5)) & (zenith[0, 0] < math.radians(85))
    return quad, n, d, sel


def _zenith_error_deg(normals, true, rays):
    """Degrees between the zeniths (angles to the ray) of two normal maps."""

    def zenith(v):
        return torch.acos((-(v * rays).sum(1)).clamp(-1.0, 1.0))

    return torch.rad2deg((zenith(normals) - zenith(true)).abs())


def test_round_trip_through_a_thin_walled_vessel():
    quad, n, d, sel = _vessel()
    priors = PolarPriors(compile=False)
    four = priors(quad, 1.52, d, interfaces=torch.tensor([4])).normals_diffuse
    one = priors(quad, 1.52, d).normals_diffuse
    err4, err1 = _zenith_error_deg(four, n, d)[0][sel], _zenith_error_deg(one, n, d)[0][sel]
    assert err4.max() < 0.05, err4.max()
    # the single-interface model reads the strong DOLP as a grazing surface
    assert err1.median() > 15.0 and err1.median() > 100 * err4.median(), (err1.median(), err4.median())
    torch.testing.assert_close(priors(quad, 1.52, d, interfaces=4).normals_diffuse, four)


def test_interfaces_are_chosen_per_sample_and_one_is_the_diffuse_model_bit_for_bit():
    quad, n, d, sel = _vessel(batch=2)
    priors = PolarPriors(compile=False)
    out = priors(quad, 1.52, d, interfaces=torch.tensor([1, 4]))
    err = _zenith_error_deg(out.normals_diffuse, n, d)
    assert err[0][sel].max() < 0.05 and err[1][sel].max() < 0.05
    base = priors(quad, 1.52, d)
    assert torch.equal(out.normals_diffuse[0], base.normals_diffuse[0])
    for field in ("intensity", "aolp", "dolp", "normals_specular1", "normals_specular2"):  # untouched by it
        assert torch.equal(getattr(out, field), getattr(base, field)), field
    assert torch.equal(priors(quad, 1.52, d, interfaces=torch.ones(2, dtype=torch.int64)).normals, base.normals)


def test_gradcheck_with_interfaces_float64():
    g = torch.Generator().manual_seed(5)
    quad = (torch.rand(2, 4, 1, 3, 3, generator=g, dtype=torch.float64) + 0.5).requires_grad_()
    eta = torch.tensor([1.5, 1.52], dtype=torch.float64, requires_grad=True)
    interfaces = torch.tensor([1, 4])
    priors = PolarPriors(compile=False)
    assert gradcheck(lambda q, e: priors(q, e, interfaces=interfaces).normals_diffuse, (quad, eta))
    # fully polarised light (ρ = 1 in sample 1): the clamp keeps the gradients finite
    pol = torch.tensor([1.0, 0.5, 0.0, 0.5], dtype=torch.float64).view(1, 4, 1, 1, 1).repeat(2, 1, 1, 2, 2)
    pol.requires_grad_()
    priors(pol, 1.52, interfaces=interfaces).normals.sum().backward()
    assert torch.isfinite(pol.grad).all()


def test_interface_errors():
    quad = torch.rand(2, 4, 3, 4, 4)
    priors = PolarPriors(compile=False)
    with pytest.raises(TypeError, match="integer tensor"):
        priors(quad, 1.5, interfaces=torch.tensor([1.0, 4.0]))
    with pytest.raises(ValueError, match=r"\(2,\) tensor"):
        priors(quad, 1.5, interfaces=torch.tensor([4]))
    with pytest.raises(ValueError, match=">= 1"):
        priors(quad, 1.5, interfaces=torch.tensor([0, 4]))
    with pytest.raises(ValueError, match="interfaces"):
        priors(quad, 1.5, interfaces=0)


def test_transmitted_false_ignores_the_interfaces():
    """The single-interface baseline: PolarPriors(transmitted=False) gives every object the diffuse model."""
    torch.manual_seed(0)
    quad = torch.rand(2, 4, 3, 8, 8)
    baseline = PolarPriors(compile=False)(quad, 1.52)
    off = PolarPriors(compile=False, transmitted=False)(quad, 1.52, interfaces=torch.tensor([4, 4]))
    on = PolarPriors(compile=False)(quad, 1.52, interfaces=torch.tensor([4, 4]))
    assert torch.equal(off.normals, baseline.normals)
    assert not torch.allclose(on.normals_diffuse, baseline.normals_diffuse)
