import math

import kornia
import pytest
import torch
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

from pppkit.geometry import egocentric_to_allocentric, matrix_to_rot6d, sample_box_views, site_encode
from pppkit.pnp import PatchPnP, PatchPnPOutput

D = torch.float64


def expected_parameters(in_channels, in_size, hidden, num_convs, fc_dims, norm="group"):
    count, channels, size = 0, in_channels, in_size
    for _ in range(num_convs):
        count += channels * hidden * 9 + (2 * hidden if norm != "none" else hidden)  # conv (+bias) / norm affine
        channels, size = hidden, math.ceil(size / 2)
    width = channels * size * size
    for dim in fc_dims:
        count += width * dim + dim
        width = dim
    return count + width * 9 + 9


@pytest.mark.parametrize("in_size, total", [(64, 8_959_241), (32, 2_667_785)])
def test_default_head_shapes_and_parameter_count(in_size, total):
    head = PatchPnP(in_size=in_size)
    n = sum(p.numel() for p in head.parameters())
    assert n == total == expected_parameters(8, in_size, 128, 3, (1024, 256))
    out = head(torch.rand(2, 8, in_size, in_size), torch.full((2, 3), 0.1))
    assert isinstance(out, PatchPnPOutput)
    assert out.rot6d.shape == (2, 6) and out.R_allo.shape == (2, 3, 3) and out.site.shape == (2, 3)
    eye = torch.eye(3).expand(2, 3, 3)
    assert torch.allclose(out.R_allo.transpose(1, 2) @ out.R_allo, eye, atol=1e-5)


@pytest.mark.parametrize("coordinates", ["normalized", "metric"])
def test_nocs_to_model_coordinates_inside_and_input_unchanged(coordinates):
    torch.manual_seed(0)
    head = PatchPnP(in_channels=5, in_size=16, hidden=16, num_groups=4, fc_dims=(32,), coordinates=coordinates).double()
    x = torch.rand(3, 5, 16, 16, dtype=D)
    extents = torch.tensor([[0.1, 0.2, 0.3], [0.05, 0.05, 0.2], [0.3, 0.1, 0.1]], dtype=D)
    before = x.clone()
    out = head(x, extents)
    assert torch.equal(x, before)
    if coordinates == "metric":  # metres
        model = (x[:, :3] - 0.5) * extents[:, :, None, None]
    else:  # units of half the largest extent: [-1, 1] along the longest axis, the box's aspect kept
        model = (x[:, :3] - 0.5) * extents[:, :, None, None] / (extents.amax(1)[:, None, None, None] / 2)
    h = head.fc(head.features(torch.cat((model, x[:, 3:]), dim=1)))
    assert torch.allclose(out.rot6d, head.fc_rot(h)) and torch.allclose(out.site, head.fc_site(h))
    # the metric head sees the object's size, the normalized one only its aspect
    assert torch.allclose(head(x, 2 * extents).rot6d, out.rot6d) == (coordinates == "normalized")
    with pytest.raises(ValueError, match="coordinates"):
        PatchPnP(coordinates="mm")


def test_decode_recovers_egocentric_pose():
    R = torch.from_numpy(Rotation.random(4, random_state=1).as_matrix())
    t = torch.tensor([[0.1, -0.05, 0.8], [0.0, 0.0, 1.0], [-0.2, 0.1, 1.3], [0.05, 0.2, 0.6]], dtype=D)
    K = torch.tensor([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]], dtype=D).expand(4, 3, 3)
    center = kornia.geometry.camera.project_points(t, K) + 7.0
    size = torch.tensor([120.0, 80.0, 150.0, 200.0], dtype=D)
    R_allo = egocentric_to_allocentric(R, t)
    out = PatchPnPOutput(matrix_to_rot6d(R_allo), R_allo, site_encode(t, K, center, size, 64))
    R_dec, t_dec = PatchPnP.decode(out, K, center, size, 64)
    assert torch.allclose(R_dec, R, atol=1e-12) and torch.allclose(t_dec, t, atol=1e-12)


@pytest.mark.parametrize("norm, activation", [("batch", "leaky_relu"), ("none", "gelu"), ("group", "silu")])
def test_configurations_and_gradients(norm, activation):
    head = PatchPnP(
        in_channels=4,
        in_size=20,
        hidden=8,
        num_convs=2,
        fc_dims=OmegaConf.create([16, 8]),
        norm=norm,
        num_groups=4,
        activation=activation,
    )
    assert sum(p.numel() for p in head.parameters()) == expected_parameters(4, 20, 8, 2, (16, 8), norm)
    out = head(torch.rand(3, 4, 20, 20), torch.full((3, 3), 0.1))
    (out.R_allo.sum() + out.site.sum()).backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in head.parameters())


def test_constructor_and_input_errors():
    with pytest.raises(ValueError, match="num_groups"):
        PatchPnP(hidden=30, num_groups=32)
    with pytest.raises(ValueError, match="norm"):
        PatchPnP(norm="layer")
    with pytest.raises(ValueError, match="activation"):
        PatchPnP(activation="tanh")
    with pytest.raises(ValueError, match="in_channels"):
        PatchPnP(in_channels=2)
    head = PatchPnP(in_size=32)
    with pytest.raises(ValueError, match="x"):
        head(torch.rand(1, 8, 64, 64), torch.ones(1, 3))
    with pytest.raises(ValueError, match="extents"):
        head(torch.rand(1, 8, 32, 32), torch.ones(1, 2))


def box_samples(n: int, size: int, seed: int, max_angle_deg: float):
    """Ideal NOCS + absolute 2D coordinates of a box, and the GT allocentric rotation / SITE (float32)."""
    K = torch.tensor([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]], dtype=D)
    v = sample_box_views(
        n,
        size,
        torch.tensor([0.2, 0.15, 0.1], dtype=D),
        K,
        (480, 640),
        max_angle_deg=max_angle_deg,
        generator=torch.Generator().manual_seed(seed),
    )
    x = torch.cat((v.nocs, v.coords2d), dim=1)
    targets = (egocentric_to_allocentric(v.R, v.t), site_encode(v.t, v.K, v.roi_center, v.roi_size, size))
    return [a.float() for a in (x, v.extents, *targets, v.R, v.K, v.roi_center, v.roi_size)]


def median_rotation_error(head, data, size):
    x, extents, _, _, R, K, center, roi = data
    with torch.no_grad():
        R_pred, _ = head.decode(head(x, extents), K, center, roi, size)
    cos = ((R_pred.transpose(1, 2) @ R).diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2
    return float(torch.rad2deg(torch.acos(cos.clamp(-1, 1))).median())


def short_fit(size, hidden, groups, fc_dims, samples, epochs, max_angle):
    torch.manual_seed(0)
    train = box_samples(samples, size, seed=0, max_angle_deg=max_angle)
    test = box_samples(300, size, seed=1, max_angle_deg=max_angle)
    head = PatchPnP(in_channels=5, in_size=size, hidden=hidden, num_groups=groups, fc_dims=fc_dims)
    untrained = median_rotation_error(head, test, size)
    identity = float(
        torch.rad2deg(torch.acos(((test[4].diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1, 1))).median()
    )
    opt = torch.optim.Adam(head.parameters(), lr=2e-3)
    steps = epochs * math.ceil(samples / 64)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=steps, pct_start=0.2)
    site_weight = torch.tensor([1.0, 1.0, 0.1])
    gen = torch.Generator().manual_seed(0)
    for _ in range(epochs):
        for idx in torch.randperm(samples, generator=gen).split(64):
            out = head(train[0][idx], train[1][idx])
            loss = (out.R_allo - train[2][idx]).abs().mean() + ((out.site - train[3][idx]).abs() * site_weight).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
    return untrained, identity, median_rotation_error(head, test, size)


def test_short_fit_beats_untrained_head():
    """~2,000 box NOCS maps (16x16, rotations within 60 deg), 20 epochs of a small head on CPU (~10 s)."""
    untrained, identity, trained = short_fit(16, 32, 8, (128,), samples=2000, epochs=20, max_angle=60.0)
    assert untrained > 60.0
    assert trained < untrained / 5.0  # well below the untrained head ...
    assert trained < 0.5 * identity  # ... and below the best constant guess: it reads the NOCS


@pytest.mark.slow
@pytest.mark.timeout(1200)  # minutes by design: above the 300 s default
def test_longer_fit_32px_wider_rotations():
    """The reduced-configuration map size (32x32) and rotations within 90 deg (a few minutes on CPU)."""
    untrained, identity, trained = short_fit(32, 32, 8, (256,), samples=3000, epochs=25, max_angle=90.0)
    assert trained < untrained / 4.0 and trained < 0.5 * identity
