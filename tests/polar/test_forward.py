import math

import pytest
import torch
from torch.autograd import gradcheck

from pppkit.polar import (
    DEFAULT_ANGLES,
    aolp,
    dolp,
    dolp_diffuse,
    dolp_specular,
    dolp_specular_complex,
    intensities_from_stokes,
    polarisation_stokes,
    render_polarisation,
    rotate_from_optical_axis,
    unpolarised_intensity,
    view_directions,
)


def _normals(theta, alpha):
    return torch.stack([torch.cos(alpha) * torch.sin(theta), torch.sin(alpha) * torch.sin(theta), -torch.cos(theta)], 1)


def _scene(dtype=torch.float64):
    theta = torch.deg2rad(torch.tensor([[[15.0, 50.0, 80.0]]], dtype=dtype))
    alpha = torch.tensor([[[0.4, 1.9, 3.0]]], dtype=dtype)
    return theta, alpha, _normals(theta, alpha)


def test_diffuse_and_specular_parts():
    theta, alpha, n = _scene()
    one, zero = torch.ones(1, 1, 1, 3, dtype=torch.float64), torch.zeros(1, 1, 1, 3, dtype=torch.float64)
    s_d = polarisation_stokes(n, None, 1.5, 2 * one, zero)
    torch.testing.assert_close(dolp(s_d)[:, 0], dolp_diffuse(theta, 1.5))
    torch.testing.assert_close(aolp(s_d)[:, 0], alpha % math.pi)
    torch.testing.assert_close(unpolarised_intensity(s_d), one)
    s_s = polarisation_stokes(n, None, 1.5, zero, one)
    torch.testing.assert_close(dolp(s_s)[:, 0], dolp_specular(theta, 1.5))
    torch.testing.assert_close(aolp(s_s)[:, 0], (alpha - math.pi / 2) % math.pi)
    # the Stokes vectors of the two parts add
    torch.testing.assert_close(polarisation_stokes(n, None, 1.5, 2 * one, one), s_d + s_s)


def test_eta_forms_and_overrides():
    theta, _, n = _scene()
    n = n.expand(2, 3, 1, 3)
    rad = torch.rand(2, 3, 1, 3, dtype=torch.float64)
    eta = torch.tensor([1.35, 2.75], dtype=torch.float64)
    per_sample = polarisation_stokes(n, None, eta, rad, rad)
    eta_map = eta.view(2, 1, 1, 1).expand(2, 1, 1, 3)
    torch.testing.assert_close(polarisation_stokes(n, None, eta_map, rad, rad), per_sample)
    torch.testing.assert_close(per_sample[1:], polarisation_stokes(n[1:], None, 2.75, rad[1:], rad[1:]))
    metal = dolp_specular_complex(theta, 2.75, 3.8).unsqueeze(1).expand(2, 1, 1, 3)
    s = polarisation_stokes(n, None, 1.5, torch.zeros_like(rad), rad, specular_dolp=metal)
    torch.testing.assert_close(dolp(s), metal.expand(2, 3, 1, 3))
    s = polarisation_stokes(
        n, None, 1.5, rad, torch.zeros_like(rad), diffuse_dolp=torch.full((2, 1, 1, 3), 0.25, dtype=torch.float64)
    )
    torch.testing.assert_close(dolp(s), torch.full((2, 3, 1, 3), 0.25, dtype=torch.float64))
    with pytest.raises(ValueError, match="specular_dolp"):
        polarisation_stokes(n, None, 1.5, rad, rad, specular_dolp=torch.zeros(2, 3, 1, 3, dtype=torch.float64))
    with pytest.raises(ValueError, match="specular"):
        polarisation_stokes(n, None, 1.5, rad, rad[:, :1])


def test_perspective_measures_zenith_from_the_ray():
    K = torch.tensor([[[50.0, 0.0, 1.0], [0.0, 50.0, 1.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    d = view_directions(K, 1, 3)
    theta, alpha, n_local = _scene()
    n = rotate_from_optical_axis(n_local, d)
    one, zero = torch.ones(1, 1, 1, 3, dtype=torch.float64), torch.zeros(1, 1, 1, 3, dtype=torch.float64)
    s = polarisation_stokes(n, d, 1.5, one, zero)
    torch.testing.assert_close(dolp(s)[:, 0], dolp_diffuse(theta, 1.5))
    torch.testing.assert_close(aolp(s)[:, 0], alpha % math.pi)


def test_render_quadruplet_and_edges():
    _, _, n = _scene(torch.float32)
    n = torch.cat([n, torch.zeros(1, 3, 1, 1), -n[..., :1]], dim=-1)  # background zero normal, back-facing normal
    rad = torch.ones(1, 3, 1, 5)
    quad = render_polarisation(n, None, 1.5, rad, rad)
    assert quad.shape == (1, 4, 3, 1, 5) and quad.dtype == torch.float32 and torch.isfinite(quad).all()
    assert (quad >= 0).all()
    s = polarisation_stokes(n, None, 1.5, rad, rad)
    torch.testing.assert_close(quad, intensities_from_stokes(s, DEFAULT_ANGLES))
    six = (0.0, 0.4, 0.9, 1.3, 2.1, 2.8)
    assert render_polarisation(n, None, 1.5, rad, rad, angles=six).shape == (1, 6, 3, 1, 5)


def test_gradcheck_and_finite_gradients():
    _, _, n = _scene()
    n = n.clone().requires_grad_()
    rad = torch.rand(1, 2, 1, 3, dtype=torch.float64, requires_grad=True)
    eta = torch.tensor([1.6], dtype=torch.float64, requires_grad=True)
    K = torch.tensor([[[40.0, 0.0, 1.0], [0.0, 40.0, 0.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    d = view_directions(K, 1, 3)
    assert gradcheck(lambda nn_, r, e: render_polarisation(nn_, d, e, r, 0.5 * r), (n, rad, eta))
    edge = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    edge = edge.T.reshape(1, 3, 1, 4).clone().requires_grad_()
    render_polarisation(
        edge, None, 1.5, torch.ones(1, 1, 1, 4, dtype=torch.float64), torch.ones(1, 1, 1, 4, dtype=torch.float64)
    ).sum().backward()
    assert torch.isfinite(edge.grad).all()
