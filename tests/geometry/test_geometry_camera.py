import pytest
import torch

from pppkit.geometry import inverse_3x3
from pppkit.polar import view_directions


def test_inverse_3x3_matches_linalg_inv():
    g = torch.Generator().manual_seed(0)
    general = torch.randn(5, 4, 3, 3, generator=g, dtype=torch.float64) + 3 * torch.eye(3, dtype=torch.float64)
    torch.testing.assert_close(inverse_3x3(general), torch.linalg.inv(general), atol=1e-12, rtol=1e-10)
    K = torch.tensor([[351.45, 0.3, 303.65], [0.0, 351.48, 251.42], [0.0, 0.0, 1.0]])
    torch.testing.assert_close(inverse_3x3(K), torch.linalg.inv(K), atol=1e-7, rtol=1e-6)
    assert inverse_3x3(K).dtype == torch.float32


def test_view_directions_unchanged_by_closed_form_inverse():
    K = torch.tensor([[[120.0, 0.0, 30.5], [0.0, 110.0, 20.25], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    v, u = torch.meshgrid(torch.arange(5.0, dtype=torch.float64), torch.arange(7.0, dtype=torch.float64), indexing="ij")
    pix = torch.stack([u, v, torch.ones_like(u)]).reshape(3, -1)
    ref = torch.linalg.solve(K, pix)
    ref = (ref / ref.norm(dim=1, keepdim=True)).reshape(1, 3, 5, 7)
    torch.testing.assert_close(view_directions(K, 5, 7), ref, atol=1e-14, rtol=0)


def test_inverse_3x3_errors():
    with pytest.raises(ValueError, match="M must have shape"):
        inverse_3x3(torch.eye(4))
    with pytest.raises(TypeError, match="M must be a floating-point"):
        inverse_3x3(torch.eye(3, dtype=torch.int64))
