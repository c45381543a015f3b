import math

import pytest
import torch
from torch.autograd import gradcheck

from pppkit.polar import (
    DEFAULT_ANGLES,
    aolp,
    dolp,
    intensities_from_stokes,
    mirror_angles,
    saturated_pixels,
    stokes_from_intensities,
    unpolarised_intensity,
)
from pppkit.polar.stokes import _design


def _random_stokes(b: int, c: int, h: int, w: int, dtype: torch.dtype, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    s0 = torch.rand(b, c, h, w, generator=g, dtype=dtype) + 0.1
    rho = torch.rand(b, c, h, w, generator=g, dtype=dtype)
    phi = torch.rand(b, c, h, w, generator=g, dtype=dtype) * math.pi
    return torch.stack([s0, s0 * rho * torch.cos(2 * phi), s0 * rho * torch.sin(2 * phi)], dim=1)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("c", [1, 3])
@pytest.mark.parametrize(
    "angles",
    [DEFAULT_ANGLES, (0.1, 0.9, 1.7, 2.9), (0.0, 0.3, 0.8, 1.4, 2.0, 2.6)],
    ids=["default", "four", "six"],
)
def test_stokes_round_trip(angles, c, dtype):
    s = _random_stokes(2, c, 5, 6, dtype)
    quad = intensities_from_stokes(s, angles)
    assert quad.shape == (2, len(angles), c, 5, 6) and quad.dtype == dtype
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    torch.testing.assert_close(stokes_from_intensities(quad, angles), s, atol=tol, rtol=tol)


def test_intensities_match_paper_equation():
    # Eq. 1: I(a) = I_un (1 + ρ cos 2(φ − a)) with I_un = S0 / 2
    s = _random_stokes(1, 3, 4, 4, torch.float64)
    i_un, rho, phi = unpolarised_intensity(s), dolp(s), aolp(s)
    quad = intensities_from_stokes(s)
    for n, a in enumerate(DEFAULT_ANGLES):
        torch.testing.assert_close(quad[:, n], i_un * (1 + rho * torch.cos(2 * (phi - a))))


def test_closed_form_equals_general_path():
    quad = torch.rand(3, 4, 3, 7, 5, dtype=torch.float64)
    pinv = _design(DEFAULT_ANGLES)[1]
    general = torch.einsum("kn,bn...->bk...", pinv, quad)
    torch.testing.assert_close(stokes_from_intensities(quad), general, atol=1e-14, rtol=0)
    # the general path for a set that only differs by a relabelling agrees too
    perm = (2, 0, 3, 1)
    angles = tuple(DEFAULT_ANGLES[p] for p in perm)
    torch.testing.assert_close(stokes_from_intensities(quad[:, list(perm)], angles), general)


def test_matches_polanalyser():
    pa = pytest.importorskip("polanalyser")
    quad = intensities_from_stokes(_random_stokes(1, 1, 9, 11, torch.float64))
    ref = pa.calcLinearStokes(quad[0, :, 0].numpy(), list(DEFAULT_ANGLES))  # (H, W, 3)
    s = stokes_from_intensities(quad)[0, :, 0].permute(1, 2, 0).numpy()
    assert abs(ref - s).max() < 1e-12
    assert abs(pa.cvtStokesToDoLP(ref) - dolp(stokes_from_intensities(quad))[0, 0].numpy()).max() < 1e-12
    ref_aolp = pa.cvtStokesToAoLP(ref) % math.pi
    ours = aolp(stokes_from_intensities(quad))[0, 0].numpy()
    diff = (ref_aolp - ours + math.pi / 2) % math.pi - math.pi / 2
    assert abs(diff).max() < 1e-12


def test_dolp_aolp_known_values_and_range():
    phi = torch.tensor([0.0, 0.3, math.pi / 2, 2.9, 3.1], dtype=torch.float64)
    s = torch.stack([torch.full_like(phi, 2.0), 0.5 * torch.cos(2 * phi), 0.5 * torch.sin(2 * phi)])[None]
    torch.testing.assert_close(dolp(s)[0], torch.full_like(phi, 0.25))
    torch.testing.assert_close(aolp(s)[0], phi)
    a = aolp(torch.randn(1, 3, 1000, dtype=torch.float32))
    assert (a >= 0).all() and (a < math.pi).all()


def test_mirror_angles_flips_aolp_sign():
    s = _random_stokes(1, 1, 3, 3, torch.float64)
    quad = intensities_from_stokes(s)
    mirrored = stokes_from_intensities(quad, mirror_angles())
    torch.testing.assert_close(aolp(mirrored), (-aolp(s)) % math.pi)
    torch.testing.assert_close(dolp(mirrored), dolp(s))


def test_edges_zero_negative_nan_and_clip():
    s = torch.tensor(
        [
            [0.0, 0.0, 0.0],  # no light
            [-1.0, 0.3, 0.1],  # negative total intensity
            [1.0, 2.0, 0.0],  # more polarised than physical (noise): clipped
            [float("nan"), 0.0, 0.0],
            [1.0, float("nan"), 0.0],
        ],
        dtype=torch.float64,
    ).T[None]
    rho, phi = dolp(s)[0], aolp(s)[0]
    assert rho[:3].tolist() == [0.0, 0.0, 1.0]
    assert torch.isnan(rho[3:]).all()
    assert phi[0] == 0 and torch.isnan(phi[4])


def test_gradcheck_and_finite_gradients_at_edges():
    s = _random_stokes(1, 1, 2, 2, torch.float64).requires_grad_()
    for fn in (dolp, aolp, unpolarised_intensity, stokes_from_intensities, intensities_from_stokes):
        x = (
            s
            if fn is not stokes_from_intensities
            else torch.rand(1, 4, 1, 2, 2, dtype=torch.float64, requires_grad=True)
        )
        assert gradcheck(fn, (x,))
    six = (0.0, 0.3, 0.8, 1.4, 2.0, 2.6)
    q6 = torch.rand(1, 6, 1, 2, 2, dtype=torch.float64, requires_grad=True)
    assert gradcheck(lambda q: stokes_from_intensities(q, six), (q6,))
    edge = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.2, 0.1]], dtype=torch.float64).T[None]
    edge.requires_grad_()
    (dolp(edge).sum() + aolp(edge).sum()).backward()
    assert torch.isfinite(edge.grad).all()


@pytest.mark.parametrize("angles", [(0.0, 0.5), (0.0, math.pi, 0.2), (0.1, 0.1, 0.1, 0.1), (0.0, float("nan"), 1.0)])
def test_degenerate_angles_raise(angles):
    with pytest.raises(ValueError, match="angles"):
        stokes_from_intensities(torch.rand(1, len(angles), 1, 2, 2), angles)


def test_shape_and_type_errors():
    with pytest.raises(ValueError, match=r"intensities.*\(1, 3, 2, 2\)"):
        stokes_from_intensities(torch.rand(1, 3, 2, 2))
    with pytest.raises(ValueError, match="stokes"):
        dolp(torch.rand(1, 4, 2, 2))
    with pytest.raises(TypeError, match="floating"):
        stokes_from_intensities(torch.ones(1, 4, 1, 2, 2, dtype=torch.int64))


def test_saturated_pixels_flags_any_clipped_polariser_image_of_any_channel():
    quad = torch.full((2, 4, 3, 2, 3), 0.4)
    quad[0, 2, 1, 1, 2] = 1.0  # one sample of one channel of the 90° image at full scale
    quad[1, 0, :, 0, 0] = 0.7
    sat = saturated_pixels(quad)
    assert sat.shape == (2, 1, 2, 3) and sat.dtype == torch.bool
    assert sat.nonzero().tolist() == [[0, 0, 1, 2]]
    assert saturated_pixels(quad, full_scale=0.7).nonzero().tolist() == [[0, 0, 1, 2], [1, 0, 0, 0]]


def test_clipping_lowers_the_dolp_that_saturated_pixels_flags():
    stokes = torch.tensor([1.6, 0.6, 0.0]).view(1, 3, 1, 1, 1)  # DOLP 0.375, I(0°) = 1.1
    quad = intensities_from_stokes(stokes)
    clipped = quad.clamp(max=1.0)
    assert bool(saturated_pixels(clipped).all()) and not bool(saturated_pixels(quad, full_scale=1.2).any())
    assert float(dolp(stokes_from_intensities(clipped))) < float(dolp(stokes)) - 0.04


def test_saturated_pixels_needs_a_five_dimensional_stack():
    with pytest.raises(ValueError, match=r"\(B, N, C, H, W\)"):
        saturated_pixels(torch.zeros(1, 4, 2, 2))
