"""PPPNet: variants, parameter counts (derived independently), shapes, gradients, priors, pose decoding, infer()."""

from __future__ import annotations

import math

import pytest
import torch

from pppkit.geometry import egocentric_to_allocentric, matrix_to_rot6d, site_encode
from pppkit.models import FUSIONS, VARIANTS, PPPNet, PPPNetOutput
from pppkit.polar import PolarPriors, render_polarisation, view_directions

PAPER = {"encoder_depth": 34, "decoder_width": 256, "in_size": 256, "out_size": 64}
REDUCED = {"encoder_depth": 18, "decoder_width": 128, "in_size": 128, "out_size": 32}
# tiny sizes for fast forward tests: same structure, small maps and a small Patch-PnP
TINY = {
    "encoder_depth": 18,
    "decoder_width": 16,
    "in_size": 64,
    "out_size": 16,
    "patch_pnp": {"hidden": 16, "fc_dims": (32,), "num_groups": 4},
}


# ---- parameter counts, re-derived from the architecture (not read off the modules) ----

TV_RESNET = {18: 11_689_512, 34: 21_797_672}  # torchvision's published counts, 1000-class fc included


def conv(cin, cout, k, bias=False):
    return cin * cout * k * k + (cout if bias else 0)


def resnet(depth, cin):
    return TV_RESNET[depth] - (512 * 1000 + 1000) + conv(cin - 3, 64, 7)


def cbr(cin, cout, k=3):
    return conv(cin, cout, k) + 2 * cout


def expected_params(variant, fusion, encoder_depth, decoder_width, in_size, out_size, C=3, F=16):
    spec, w = VARIANTS[variant], decoder_width
    if not spec.polarised:
        encoders, fusions, n_enc = resnet(encoder_depth, C), 0, 1
    elif fusion == "concat":
        encoders, fusions, n_enc = resnet(encoder_depth, 4 * C + 3 + (9 if spec.priors else 0)), 0, 1
    else:
        fusions = cbr(C, F) + cbr(2, F) + cbr(1, F) + cbr(6 * F, F, 1)
        encoders, n_enc = resnet(encoder_depth, F), 1
        if spec.priors:
            fusions += cbr(3, F) + cbr(3 * F, F, 1)
            encoders, n_enc = 2 * encoders, 2
    skips = {4: (256, 128, 64), 2: (256, 128, 64, 64)}[in_size // out_size]
    decoder = cbr(512 * n_enc, w) + sum(cbr(w + n_enc * c, w) + cbr(w, w) for c in skips)
    heads = (w + 1) * (1 + 3 + (3 if spec.normals else 0))
    pnp_in, h = 3 + (3 if spec.normals else 0) + 2, 128
    pnp = conv(pnp_in, h, 3) + 2 * h + 2 * (conv(h, h, 3) + 2 * h)
    pnp += (h * (out_size // 8) ** 2 + 1) * 1024 + (1024 + 1) * 256 + (256 + 1) * (6 + 3)
    return fusions + encoders + decoder + heads + pnp


@pytest.mark.parametrize("config", [PAPER, REDUCED], ids=["paper", "reduced"])
@pytest.mark.parametrize("fusion", FUSIONS)
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_parameter_counts(variant, fusion, config):
    with torch.device("meta"):  # counts without allocating or initialising 60 M weights
        net = PPPNet(variant, fusion, **config)
    assert sum(p.numel() for p in net.parameters()) == expected_params(variant, fusion, **config)


def test_documented_parameter_counts():
    # the figures docs/models.md quotes
    with torch.device("meta"):
        counts = {
            name: sum(p.numel() for p in PPPNet(**cfg).parameters())
            for name, cfg in (("paper", PAPER), ("reduced", REDUCED))
        }
    assert counts == {"paper": 59_581_920, "reduced": 28_205_408}


def test_encoders_per_variant():
    with torch.device("meta"):
        got = {(v, f): sorted(PPPNet(v, f, **REDUCED).encoders) for v in VARIANTS for f in FUSIONS}
    assert got[("full", "dual")] == ["physical", "polar"]
    assert got[("full", "concat")] == ["joint"]
    assert got[("polar_rgb", "dual")] == got[("polar_rgb_normals", "dual")] == ["polar"]
    assert got[("rgb", "dual")] == got[("rgb", "concat")] == ["rgb"]


# ---- forward shapes, gradients ----


@pytest.fixture(scope="module")
def tiny_full():
    """One tiny full model in eval mode, shared by the tests that only read it."""
    torch.manual_seed(0)
    return PPPNet(**TINY).eval()


def inputs(B=2, S=64, s=16, C=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    quad = torch.rand(B, 4, C, S, S, generator=g)
    eta = torch.full((B,), 1.5)
    coords = torch.rand(B, 2, s, s, generator=g)
    extents = torch.full((B, 3), 0.1)
    return quad, eta, coords, extents


def check_output(out, B, s, normals):
    assert isinstance(out, PPPNetOutput)
    assert out.mask_logits.shape == (B, 1, s, s)
    assert out.nocs.shape == (B, 3, s, s) and out.nocs.min() >= 0 and out.nocs.max() <= 1
    assert out.rot6d.shape == (B, 6) and out.R_allo.shape == (B, 3, 3) and out.site.shape == (B, 3)
    eye = torch.eye(3).expand(B, 3, 3)
    torch.testing.assert_close(out.R_allo @ out.R_allo.transpose(1, 2), eye, atol=1e-5, rtol=0)
    if normals:
        assert out.normals.shape == (B, 3, s, s)
        torch.testing.assert_close(out.normals.norm(dim=1), torch.ones(B, s, s), atol=1e-5, rtol=0)
    else:
        assert out.normals is None


@pytest.mark.parametrize("fusion", FUSIONS)
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_forward_shapes_and_gradients_reach_every_parameter(variant, fusion):
    torch.manual_seed(0)
    net = PPPNet(variant, fusion, **TINY)
    out = net(*inputs())
    check_output(out, 2, 16, VARIANTS[variant].normals)
    loss = out.mask_logits.mean() + out.nocs.mean() + out.rot6d.pow(2).mean() + out.site.mean()
    if out.normals is not None:
        loss = loss + out.normals[:, 2].mean()
    loss.backward()
    dead = [n for n, p in net.named_parameters() if p.grad is None or not torch.any(p.grad != 0)]
    assert dead == []


@pytest.mark.parametrize("fusion", FUSIONS)
def test_paper_width_and_depth_at_tiny_input(fusion):
    net = PPPNet("full", fusion, encoder_depth=34, decoder_width=256, in_size=64, out_size=16).eval()
    with torch.no_grad():
        check_output(net(*inputs(B=1)), 1, 16, True)


def test_reduced_config_at_its_size_and_mono_camera():
    net = PPPNet(**REDUCED, image_channels=1).eval()
    with torch.no_grad():
        check_output(net(*inputs(B=1, S=128, s=32, C=1)), 1, 32, True)


def test_out_size_half_of_input_and_other_coord_channels():
    net = PPPNet(**{**TINY, "out_size": 32}, coord_channels=3).eval()
    quad, eta, _, extents = inputs()
    with torch.no_grad():
        check_output(net(quad, eta, torch.rand(2, 3, 32, 32), extents), 2, 32, True)


def test_rgb_variant_sees_only_the_mean_image():
    torch.manual_seed(0)
    net = PPPNet("rgb", **TINY).eval()
    quad, eta, coords, extents = inputs()
    # same mean image, different polarisation: identical outputs
    delta = torch.rand(2, 1, 3, 64, 64) * 0.1
    swap = quad + torch.cat([delta, -delta, delta, -delta], 1)
    with torch.no_grad():
        a, b = net(quad, eta, coords, extents), net(swap, eta, coords, extents)
    torch.testing.assert_close(a.nocs, b.nocs, atol=1e-5, rtol=1e-5)
    polar = PPPNet("polar_rgb", **TINY).eval()
    with torch.no_grad():
        assert not torch.allclose(
            polar(quad, eta, coords, extents).nocs, polar(swap, eta, coords, extents).nocs, atol=1e-4
        )


def test_pnp_input_channels_follow_the_normals_head(tiny_full):
    quad, eta, coords, _ = inputs()
    for net, channels in ((PPPNet("polar_rgb", **TINY).eval(), 5), (tiny_full, 8)):
        assert net.pnp.in_channels == channels
        maps = net.decode(net.encode(quad, net.compute_priors(quad, eta)))
        x = net.pnp_input(maps, coords)
        torch.testing.assert_close(x[:, :3], maps.nocs)
        torch.testing.assert_close(x[:, -2:], coords)


@pytest.mark.parametrize("mode", ["mul", "concat"])
def test_pnp_input_mask_attention(mode):
    torch.manual_seed(0)
    quad, eta, coords, extents = inputs()
    net = PPPNet(mask_attention=mode, **TINY).eval()
    with torch.no_grad():
        maps = net.decode(net.encode(quad, net.compute_priors(quad, eta)))
        x = net.pnp_input(maps, coords)
    probability = torch.sigmoid(maps.mask_logits)
    if mode == "mul":
        assert net.pnp.in_channels == 8
        torch.testing.assert_close(x[:, :3], maps.nocs * probability)
        torch.testing.assert_close(x[:, 3:6], maps.normals * probability)
    else:
        assert net.pnp.in_channels == 9
        torch.testing.assert_close(x[:, :6], torch.cat([maps.nocs, maps.normals], 1))
        torch.testing.assert_close(x[:, 6:7], probability)
    torch.testing.assert_close(x[:, -2:], coords)
    with torch.no_grad():
        out = net(quad, eta, coords, extents)
    assert out.R_allo.shape == (quad.shape[0], 3, 3)


def test_pnp_grad_scales_only_the_pose_gradient_reaching_the_maps():
    quad, eta, coords, extents = inputs()
    grads, outs = {}, {}
    for factor in (1.0, 0.25, 0.0):
        torch.manual_seed(0)
        net = PPPNet(pnp_grad=factor, **TINY).double()
        out = net(quad.double(), eta.double(), coords.double(), extents.double())
        (out.R_allo.sum() + out.site.square().sum()).backward()
        outs[factor] = out
        grads[factor] = {n: p.grad.clone() for n, p in net.named_parameters() if p.grad is not None}
    for factor in (0.25, 0.0):
        for a, b in zip(outs[factor], outs[1.0]):
            assert torch.equal(a, b)  # the forward pass is unchanged, bit for bit
        for name, g in grads[1.0].items():
            expected = g if name.startswith("pnp.") else factor * g
            torch.testing.assert_close(grads[factor].get(name, torch.zeros_like(g)), expected, msg=name)
    assert any(g.abs().sum() > 0 for n, g in grads[1.0].items() if n.startswith("decoder."))


def test_mask_attention_rejects_unknown_mode():
    with pytest.raises(ValueError, match="mask_attention"):
        PPPNet(mask_attention="add", **TINY)


# ---- priors: perspective (K_roi) vs orthographic ----


def sphere_scene(S=64, f=55.0, radius=1.0, depth=3.0):
    """Unit-sphere normals seen through a wide ROI camera; returns K_roi, quad, GT normals, mask, rays."""
    K = torch.tensor([[[f, 0.0, (S - 1) / 2 + 6], [0.0, f, (S - 1) / 2 - 4], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    rays = view_directions(K, S, S)
    centre = torch.tensor([0.3, -0.2, depth], dtype=torch.float64).view(1, 3, 1, 1)
    b = (rays * centre).sum(1, keepdim=True)
    disc = b**2 - (centre.pow(2).sum(1, keepdim=True) - radius**2)
    hit = disc > 0
    dist = b - disc.clamp_min(0).sqrt()
    normals = torch.where(
        hit, (rays * dist - centre) / radius, torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).view(1, 3, 1, 1)
    )
    quad = render_polarisation(
        normals, rays, 1.5, torch.ones(1, 3, S, S, dtype=torch.float64), torch.zeros(1, 3, S, S, dtype=torch.float64)
    )
    return K, quad, normals, hit, rays


def ambiguity_aware_error(pred, gt, rays):
    """Angle (deg) to GT, minimised over the π-azimuth ambiguity about the ray and about the optical axis."""
    about_ray = 2 * (pred * rays).sum(1, keepdim=True) * rays - pred
    about_z = pred * torch.tensor([-1.0, -1.0, 1.0], dtype=pred.dtype).view(1, 3, 1, 1)
    cos = torch.stack([(c * gt).sum(1) for c in (pred, about_ray, about_z)]).amax(0)
    return torch.rad2deg(torch.acos(cos.clamp(-1, 1)))


def test_perspective_priors_recover_sphere_normals_orthographic_do_not(tiny_full):
    K, quad, normals, hit, rays = sphere_scene()
    net = tiny_full  # the priors have no weights: float64 input stays float64
    zenith = torch.rad2deg(torch.acos((-normals * rays).sum(1, keepdim=True)))
    valid = (hit & (zenith > 15) & (zenith < 70))[:, 0]
    assert valid.sum() > 300
    persp = net.compute_priors(quad, torch.tensor([1.5], dtype=torch.float64), K)
    ortho = net.compute_priors(quad, torch.tensor([1.5], dtype=torch.float64))
    err_p = ambiguity_aware_error(persp.normals_diffuse, normals, rays)[valid]
    err_o = ambiguity_aware_error(ortho.normals_diffuse, normals, rays)[valid]
    assert err_p.median() < 0.1 and err_p.max() < 1.0
    assert err_o.median() > 2.0
    # the network wires exactly PolarPriors(view_directions(K_roi, S, S))
    ref = PolarPriors()(quad, 1.5, view_directions(K, 64, 64))
    torch.testing.assert_close(persp.normals, ref.normals)


def test_forward_uses_k_roi(tiny_full):
    net = tiny_full
    quad, eta, coords, extents = inputs()
    K = torch.tensor([[40.0, 0, 31.5], [0, 40.0, 31.5], [0, 0, 1]]).expand(2, 3, 3)
    with torch.no_grad():
        a, b = net(quad, eta, coords, extents), net(quad, eta, coords, extents, K)
    assert not torch.allclose(a.nocs, b.nocs, atol=1e-4)


# ---- pose decoding ----


def test_decode_pose_inverts_site_and_allocentric(tiny_full):
    torch.manual_seed(0)
    net = tiny_full
    B = 3
    R = torch.linalg.qr(torch.randn(B, 3, 3))[0]
    R = R * torch.linalg.det(R).sign()[:, None, None]
    t = torch.tensor([[0.05, -0.02, 0.6], [-0.1, 0.04, 0.9], [0.0, 0.0, 0.5]])
    K = torch.tensor([[351.45, 0, 303.65], [0, 351.48, 251.42], [0, 0, 1]]).expand(B, 3, 3)
    roi_center = torch.tensor([[320.0, 240.0], [250.0, 260.0], [300.0, 250.0]])
    roi_size = torch.tensor([120.0, 90.0, 150.0])
    R_allo = egocentric_to_allocentric(R, t)
    site = site_encode(t, K, roi_center, roi_size, net.out_size)
    out = PPPNetOutput(
        torch.zeros(B, 1, 16, 16), None, torch.zeros(B, 3, 16, 16), matrix_to_rot6d(R_allo), R_allo, site
    )
    R_dec, t_dec = net.decode_pose(out, K, roi_center, roi_size)
    torch.testing.assert_close(R_dec, R, atol=1e-5, rtol=0)
    torch.testing.assert_close(t_dec, t, atol=1e-5, rtol=0)


# ---- bf16 + channels_last inference ----


def test_infer_matches_forward():
    torch.manual_seed(0)
    net = PPPNet(**TINY).eval()
    x = inputs()
    with torch.no_grad():
        ref = net(*x)
    exact = net.infer(*x, bf16=False, channels_last=False)
    for name, a, b in zip(ref._fields, ref, exact):
        torch.testing.assert_close(a, b, msg=name)
    fast = net.infer(*x, bf16=True)  # bf16 trunk, channels-last weights
    assert net.encoders["polar"].conv1.weight.is_contiguous(memory_format=torch.channels_last)
    assert all(t.dtype == torch.float32 for t in fast if t is not None)
    assert (fast.nocs - ref.nocs).abs().max() < 0.05
    assert (fast.normals - ref.normals).abs().max() < 0.1
    # channels-last weights change nothing in float32
    with torch.no_grad():
        torch.testing.assert_close(net(*x).nocs, ref.nocs, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("native", [False, True])
def test_infer_uses_bf16_by_default_only_where_native(monkeypatch, native):
    import pppkit.models.pppnet as pppnet_module

    monkeypatch.setattr(pppnet_module, "cpu_has_native_bf16", lambda: native)
    torch.manual_seed(0)
    net = PPPNet(**TINY).eval()
    x = inputs()
    default = net.infer(*x)
    explicit = net.infer(*x, bf16=native)
    for name, a, b in zip(default._fields, default, explicit):
        torch.testing.assert_close(a, b, msg=name)
    if not native:  # float32 trunk: forward's values
        with torch.no_grad():
            torch.testing.assert_close(default.nocs, net(*x).nocs, atol=1e-5, rtol=1e-5)


def test_training_still_works_after_infer():
    net = PPPNet(**TINY).eval()
    x = inputs()
    net.infer(*x)
    net.train()
    out = net(*x)
    (out.nocs.mean() + out.site.mean()).backward()
    assert net.encoders["polar"].conv1.weight.grad is not None


def test_infer_needs_eval_mode():
    with pytest.raises(RuntimeError, match="eval"):
        PPPNet(**TINY).infer(*inputs())


# ---- errors ----


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"variant": "depth"}, "variant"),
        ({"fusion": "late"}, "fusion"),
        ({"patch_pnp": {"in_channels": 5}}, "in_channels"),
        ({"out_size": 12}, "in_size"),
        ({"pnp_grad": -0.5}, "pnp_grad"),
    ],
)
def test_bad_configuration(kwargs, match):
    with torch.device("meta"), pytest.raises(ValueError, match=match):
        PPPNet(**{**TINY, **kwargs})


@torch.no_grad()
def test_bad_inputs(tiny_full):
    net = tiny_full
    quad, eta, coords, extents = inputs()
    with pytest.raises(ValueError, match="quad"):
        net(quad[:, :, :, :32, :32], eta, coords, extents)
    with pytest.raises(ValueError, match="eta"):
        net(quad, eta[:1], coords, extents)
    with pytest.raises(ValueError, match="coords2d"):
        net(quad, eta, coords[:, :1], extents)
    with pytest.raises(ValueError, match="extents"):
        net(quad, eta, coords, extents[:, :2])
    with pytest.raises(ValueError, match="K_roi"):
        net(quad, eta, coords, extents, torch.eye(3))
    assert math.isfinite(float(net(quad, 1.5, coords, extents).site.sum()))  # a float eta is fine
