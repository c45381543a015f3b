import math

import pytest
import torch
from torch.autograd import gradcheck

from pppkit.polar import (
    dolp_diffuse,
    dolp_specular,
    physical_normals,
    rotate_from_optical_axis,
    rotate_to_optical_axis,
    view_directions,
)


def _K(b: int = 1, dtype=torch.float64) -> torch.Tensor:
    K = torch.tensor([[351.45, 0.0, 303.65], [0.0, 351.48, 251.42], [0.0, 0.0, 1.0]], dtype=dtype)
    return K.expand(b, 3, 3)


def test_view_directions_project_back_to_their_pixels():
    K = _K(2)
    d = view_directions(K, 12, 16)
    assert d.shape == (2, 3, 12, 16) and d.dtype == torch.float64
    torch.testing.assert_close(d.norm(dim=1), torch.ones(2, 12, 16, dtype=torch.float64))
    proj = torch.einsum("bij,bjhw->bihw", K, d)
    u, v = proj[:, 0] / proj[:, 2], proj[:, 1] / proj[:, 2]
    vv, uu = torch.meshgrid(
        torch.arange(12.0, dtype=torch.float64), torch.arange(16.0, dtype=torch.float64), indexing="ij"
    )
    torch.testing.assert_close(u, uu.expand_as(u))
    torch.testing.assert_close(v, vv.expand_as(v))
    with pytest.raises(ValueError, match=r"K must be \(B, 3, 3\)"):
        view_directions(torch.eye(3), 4, 4)


def test_ray_rotation_is_a_rotation_onto_the_ray_and_stable_on_axis():
    d = torch.nn.functional.normalize(torch.randn(1, 3, 5, 5, dtype=torch.float64), dim=1)
    d = torch.where(d[:, 2:] < 0, -d, d)
    d[0, :, 0, 0] = torch.tensor([0.0, 0.0, 1.0])  # exactly on the optical axis
    z = torch.zeros_like(d)
    z[:, 2] = 1
    torch.testing.assert_close(rotate_from_optical_axis(z, d), d)
    v = torch.randn(1, 3, 5, 5, dtype=torch.float64)
    w = rotate_from_optical_axis(v, d)
    torch.testing.assert_close(w.norm(dim=1), v.norm(dim=1))
    torch.testing.assert_close(rotate_to_optical_axis(w, d), v)
    torch.testing.assert_close(w[0, :, 0, 0], v[0, :, 0, 0])  # identity on the axis
    # R is proper (det +1): it maps x × y = z consistently
    ex, ey = torch.zeros_like(d), torch.zeros_like(d)
    ex[:, 0], ey[:, 1] = 1, 1
    cross = torch.linalg.cross(rotate_from_optical_axis(ex, d), rotate_from_optical_axis(ey, d), dim=1)
    torch.testing.assert_close(cross, d)
    d.requires_grad_()
    rotate_from_optical_axis(v, d).sum().backward()
    assert torch.isfinite(d.grad).all()


@pytest.mark.parametrize("eta", [1.5, torch.tensor([1.35, 2.75])])
def test_physical_normals_analytic(eta):
    b = 2
    theta = torch.deg2rad(torch.tensor([10.0, 40.0, 75.0], dtype=torch.float64)).view(1, 1, 3).expand(b, 2, 3)
    alpha = torch.tensor([0.2, 2.5], dtype=torch.float64).view(1, 2, 1).expand(b, 2, 3)
    eta_map = eta if isinstance(eta, float) else eta.double().view(b, 1, 1)
    n_true = torch.stack(
        [torch.cos(alpha) * torch.sin(theta), torch.sin(alpha) * torch.sin(theta), -torch.cos(theta)], 1
    )
    n_d, _, _ = physical_normals(alpha, dolp_diffuse(theta, eta_map), eta)
    torch.testing.assert_close(n_d, n_true)
    # specular: AOLP = α − π/2 (mod π)
    n_s1, n_s2 = physical_normals((alpha - math.pi / 2) % math.pi, dolp_specular(theta, eta_map), eta)[1:]
    below = (theta < torch.atan(torch.as_tensor(eta_map))).unsqueeze(1)
    n_s = torch.where(below, n_s1, n_s2)
    flip = torch.tensor([-1.0, -1.0, 1.0], dtype=torch.float64).view(1, 3, 1, 1)
    err = torch.minimum((n_s - n_true).abs().amax(1), (n_s * flip - n_true).abs().amax(1))
    assert err.max() < 1e-12


def test_physical_normals_unit_facing_camera_and_edges():
    g = torch.Generator().manual_seed(1)
    aolp = torch.rand(2, 6, 6, generator=g) * math.pi
    dolp = torch.rand(2, 6, 6, generator=g) * 1.2 - 0.1  # includes < 0, > diffuse max, > 1
    dolp[0, 0, 0] = float("nan")
    d = view_directions(_K(2, torch.float32), 6, 6)
    for n in physical_normals(aolp, dolp, 1.5, d):
        assert n.shape == (2, 3, 6, 6)
        ok = torch.ones(2, 6, 6, dtype=torch.bool)
        ok[0, 0, 0] = False
        assert torch.isnan(n[0, :, 0, 0]).all() and torch.isfinite(n.permute(0, 2, 3, 1)[ok]).all()
        torch.testing.assert_close(n.norm(dim=1)[ok], torch.ones(int(ok.sum())))
        assert ((n * d).sum(1)[ok] <= 1e-6).all()
    n_d = physical_normals(aolp, dolp.nan_to_num(1.0).clamp(min=0.9), 1.5)[0]
    assert n_d[:, 2].abs().max() < 1e-3  # clipped at the diffuse maximum: θ = 90°, not beyond


def test_physical_normals_gradcheck_and_shapes():
    aolp = (torch.rand(1, 2, 3, dtype=torch.float64) * 3).requires_grad_()
    dolp = (torch.rand(1, 2, 3, dtype=torch.float64) * 0.3 + 0.02).requires_grad_()
    d = view_directions(_K(1), 2, 3)
    assert gradcheck(lambda a, r: physical_normals(a, r, 1.5, d), (aolp, dolp))
    edge = torch.tensor([[[0.0, 0.3846153846153846, 1.0]]], dtype=torch.float64, requires_grad=True)
    torch.cat(physical_normals(torch.zeros(1, 1, 3, dtype=torch.float64), edge, 1.5, None), 1).sum().backward()
    assert torch.isfinite(edge.grad).all()
    with pytest.raises(ValueError, match="same shape"):
        physical_normals(torch.zeros(1, 2, 3), torch.zeros(1, 3, 3), 1.5)
    with pytest.raises(ValueError, match="view_dirs"):
        physical_normals(torch.zeros(1, 2, 3), torch.zeros(1, 2, 3), 1.5, torch.zeros(1, 3, 3, 2))
    # (B, 1, H, W) maps as returned by PolarPriors are accepted too
    assert physical_normals(torch.zeros(1, 1, 2, 3), torch.zeros(1, 1, 2, 3), 1.5)[0].shape == (1, 3, 2, 3)
