import math

import pytest
import torch

from pppkit.data import PhotometricAugment, SimulatedPolarDataset, add_sensor_noise
from pppkit.polar import aolp, dolp, stokes_from_intensities


def _gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _polarised_quad(batch: int = 2, size: int = 12, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """``(B, 4, 3, H, W)`` quadruplets of a random partially polarised scene, below 0.5 of full scale."""
    g = _gen(1)
    s0 = 0.1 + 0.3 * torch.rand(batch, 1, 3, size, size, generator=g, dtype=dtype)
    rho = 0.05 + 0.75 * torch.rand(batch, 1, 3, size, size, generator=g, dtype=dtype)  # AOLP well defined
    phi = math.pi * torch.rand(batch, 1, 3, size, size, generator=g, dtype=dtype)
    a = torch.tensor([0.0, 0.25, 0.5, 0.75], dtype=dtype).view(1, 4, 1, 1, 1) * math.pi
    return 0.5 * s0 * (1 + rho * torch.cos(2 * (a - phi)))


def _aolp_dolp(quad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    stokes = stokes_from_intensities(quad)
    return aolp(stokes), dolp(stokes)


def _angle_diff(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """AOLP difference modulo pi."""
    return torch.remainder(a - b + math.pi / 2, math.pi) - math.pi / 2


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_gain_and_white_balance_keep_aolp_and_dolp(dtype):
    quad = _polarised_quad(dtype=dtype)
    out = PhotometricAugment(gain=(0.7, 1.4), white_balance=0.2)(quad, _gen())
    assert out.dtype == dtype and out.shape == quad.shape
    assert out.max() < 1  # no clipping with these gains
    (phi0, rho0), (phi1, rho1) = _aolp_dolp(quad), _aolp_dolp(out)
    tol = 1e-5 if dtype == torch.float32 else 1e-12
    assert torch.allclose(rho1, rho0, atol=tol)
    assert _angle_diff(phi1, phi0).abs().max() < 20 * tol  # float32: a few ulp of S1, S2 over DOLP 0.05
    # the image did change: one factor per sample and colour channel
    ratio = out / quad
    assert torch.allclose(ratio, ratio[:, :1, :, :1, :1].expand_as(ratio), rtol=10 * tol)
    per_channel = ratio[:, 0, :, 0, 0]
    assert (per_channel - 1).abs().max() > 0.01
    assert not torch.allclose(per_channel[:, 0], per_channel[:, 1])


def test_intensity_scales_with_the_gain():
    quad = _polarised_quad(batch=64)
    out = PhotometricAugment(gain=(0.7, 1.4))(quad, _gen())
    k = (out / quad)[:, 0, 0, 0, 0]
    assert torch.allclose(out, quad * k.view(-1, 1, 1, 1, 1))  # grey gain: same for all channels
    assert 0.7 <= k.min() and k.max() <= 1.4 and k.max() / k.min() > 1.5
    # log-uniform: the geometric mean of the range in the middle
    assert abs(k.log().mean().item() - math.log(math.sqrt(0.7 * 1.4))) < 0.06
    fixed = PhotometricAugment(gain=(1.3, 1.3), white_balance=0.1)(quad, _gen())
    # white balance has geometric mean 1 over the channels: the exposure stays 1.3
    assert torch.allclose((fixed / quad)[:, 0, :, 0, 0].log().mean(1).exp(), torch.full((64,), 1.3, dtype=quad.dtype))


def test_per_image_jitter_would_change_dolp():
    # what the test above guards against: independent gains per polariser image
    quad = _polarised_quad()
    jitter = 1 + 0.1 * (2 * torch.rand(2, 4, 3, 1, 1, generator=_gen(), dtype=quad.dtype) - 1)
    (phi0, rho0), (phi1, rho1) = _aolp_dolp(quad), _aolp_dolp(quad * jitter)
    assert (rho1 - rho0).abs().max() > 0.02
    assert _angle_diff(phi1, phi0).abs().max() > 0.01


def test_noise_mean_and_variance():
    x = torch.full((4, 3, 200, 200), 0.3, dtype=torch.float64)
    shot, read = 1e-3, 0.01
    y = add_sensor_noise(x, shot, read, _gen())
    var = shot * 0.3 + read**2
    assert abs((y - x).mean().item()) < 3 * math.sqrt(var / y.numel())
    assert abs((y - x).var().item() / var - 1) < 0.02
    # shot noise grows with the signal; read noise alone does not
    bright = add_sensor_noise(torch.full_like(x, 0.8), shot, 0.0, _gen())
    dark = add_sensor_noise(torch.full_like(x, 0.2), shot, 0.0, _gen())
    assert abs(bright.var().item() / dark.var().item() - 4.0) < 0.1
    # through the module: noise around the scaled signal, clipped at full scale
    aug = PhotometricAugment(gain=(2.0, 2.0), shot_noise=shot, read_noise=read)
    z = aug(x, _gen())
    assert abs(z.mean().item() - 0.6) < 1e-3 and abs(z.var().item() / (shot * 0.6 + read**2) - 1) < 0.02
    assert aug(torch.full_like(x, 0.6), _gen()).max() == 1.0


def test_quantisation_and_probability():
    quad = _polarised_quad()
    q = PhotometricAugment(bits=8, read_noise=0.01)(quad, _gen())
    assert torch.allclose(q * 255, torch.round(q * 255))
    assert torch.equal(PhotometricAugment(gain=(0.5, 0.6), prob=0.0)(quad, _gen()), quad)
    out = PhotometricAugment(gain=(0.5, 0.6), prob=0.5)(_polarised_quad(batch=200), _gen())
    kept = (out == _polarised_quad(batch=200)).flatten(1).all(1)
    assert 60 < kept.sum() < 140


def test_seeded_unbatched_and_not_in_place():
    aug = PhotometricAugment(gain=(0.7, 1.4), white_balance=0.1, shot_noise=1e-4, read_noise=2e-3, bits=8)
    quad = _polarised_quad(batch=1, dtype=torch.float32)[0]
    before = quad.clone()
    a, b, c = aug(quad, _gen(5)), aug(quad, _gen(5)), aug(quad, _gen(6))
    assert a.shape == quad.shape and torch.equal(a, b) and not torch.equal(a, c)
    assert torch.equal(quad, before)
    # differentiable where the maths is
    x = quad.clone().requires_grad_(True)
    PhotometricAugment(gain=(0.7, 1.4), shot_noise=1e-4)(x, _gen()).sum().backward()
    assert torch.isfinite(x.grad).all() and (x.grad > 0).all()


@pytest.mark.parametrize(
    "config, key",
    [
        ({"gain": [1.4, 0.7]}, "gain"),
        ({"gain": 1.2}, "gain"),
        ({"white_balance": -0.1}, "white_balance"),
        ({"shot_noise": -1e-4}, "shot_noise"),
        ({"read_noise": float("nan")}, "read_noise"),
        ({"bits": 8.0}, "bits"),
        ({"prob": 1.5}, "prob"),
        ({"colour_jitter": 0.1}, "colour_jitter"),
    ],
)
def test_bad_config_names_the_key(config, key):
    with pytest.raises(ValueError, match=key):
        PhotometricAugment.from_any(config)


def test_bad_inputs():
    aug = PhotometricAugment()
    with pytest.raises(ValueError, match="quad"):
        aug(torch.zeros(3, 3, 8, 8))
    with pytest.raises(TypeError, match="quad"):
        aug(torch.zeros(4, 3, 8, 8, dtype=torch.uint8))
    with pytest.raises(TypeError, match="augment"):
        PhotometricAugment.from_any([("gain", [1, 2])])


def test_training_samples_are_augmented_deterministically(small_camera):
    kw = {"length": 2, "seed": 3, "camera": small_camera, "in_size": 32, "out_size": 8}
    aug = {"gain": [0.5, 0.6], "white_balance": 0.1}
    plain = SimulatedPolarDataset(["cup"], **kw)
    augmented = SimulatedPolarDataset(["cup"], augment=aug, **kw)
    a, b = plain[(1, 4)], augmented[(1, 4)]
    assert torch.equal(augmented[(1, 4)]["quad"], b["quad"])  # (seed, epoch) fixes the sample
    assert not torch.equal(b["quad"], augmented[(1, 5)]["quad"])
    for key in a:  # the same ROI and targets: only the images changed
        if key != "quad":
            assert torch.equal(a[key], b[key]), key
    ratio = (b["quad"] / a["quad"])[a["quad"] > 0.05]  # gain 0.5-0.6 times white balance within +-14 %
    assert 0.43 < ratio.min() and ratio.max() < 0.69
    with pytest.raises(ValueError, match="augment"):
        SimulatedPolarDataset(["cup"], augment=aug, train=False, **kw)
