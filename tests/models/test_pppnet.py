"""PPPNet: compositions, parameter counts (derived independently), shapes, gradients, priors, pose decoding, infer()."""

from __future__ import annotations

import math
from functools import cache
from typing import Any, NamedTuple

import pytest
import torch

from pppkit.apps.compose import model_config
from pppkit.config import instantiate_config
from pppkit.geometry import egocentric_to_allocentric, matrix_to_rot6d, site_encode
from pppkit.models import PoseOutput
from pppkit.polar import PolarPriors, render_polarisation, view_directions

PAPER = {"encoder_depth": 34, "decoder_width": 256, "in_size": 256, "out_size": 64}
REDUCED = {"encoder_depth": 18, "decoder_width": 128, "in_size": 128, "out_size": 32}
SIZES = {"paper": PAPER, "cpu": REDUCED}  # conf/model/size entry -> its figures
# tiny sizes for fast forward tests: same structure, small maps and a small Patch-PnP
TINY = (
    "model/size=tiny",
    "model_size.decoder_width=16",
    "model_size.pnp.hidden=16",
    "model_size.pnp.fc_dims=[32]",
    "model_size.pnp.num_groups=4",
    "model.channels_last=false",
)


class Spec(NamedTuple):
    """What a composition holds, written out here independently of the yaml files."""

    polarised: bool  #: reads the four polarised images + AOLP/DOLP (else their mean only)
    priors: bool  #: the three physical prior normal maps feed an encoder
    normals: bool  #: normals output head
    joint: bool  #: every input stacked into one encoder (ConcatInputs) instead of one branch each


# id -> (conf/model entry, overrides, spec): the paper's ablations, each also with one joint encoder
COMPOSITIONS: dict[str, tuple[str, tuple[str, ...], Spec]] = {
    "pppnet": ("pppnet", (), Spec(True, True, True, False)),
    "concat": ("concat", (), Spec(True, True, True, True)),
    "polar_rgb_normals": ("polar_rgb_normals", (), Spec(True, False, True, False)),
    "polar_rgb_normals/concat": (
        "concat",
        ("model.branches.joint.fusion.normals=false",),
        Spec(True, False, True, True),
    ),
    "polar_rgb": ("polar_rgb", (), Spec(True, False, False, False)),
    "polar_rgb/concat": (
        "concat",
        ("model.branches.joint.fusion.normals=false", "model.heads.normals=false"),
        Spec(True, False, False, True),
    ),
    "rgb": ("rgb", (), Spec(False, False, False, False)),
}


@cache
def _config(model: str, overrides: tuple[str, ...]) -> dict[str, Any]:
    return model_config(model, overrides)  # Hydra composes once per (model, overrides) in this module


def build(model: str = "pppnet", *overrides: str, size: tuple[str, ...] = TINY):
    """A fresh network (new weights from the current seed) of ``conf/model/<model>.yaml`` with overrides."""
    return instantiate_config(_config(model, (*size, *overrides)))


def composition(name: str, size: tuple[str, ...] = TINY):
    model, overrides, _ = COMPOSITIONS[name]
    return build(model, *overrides, size=size)


def fields(out: PoseOutput) -> dict[str, torch.Tensor]:
    """Every tensor of an output by name, the priors' included (None fields left out)."""
    flat = {k: v for k, v in out._asdict().items() if k != "priors" and v is not None}
    if out.priors is not None:
        flat.update({f"priors.{k}": v for k, v in out.priors._asdict().items()})
    return flat


# ---- parameter counts, re-derived from the architecture (not read off the modules) ----

TV_RESNET = {18: 11_689_512, 34: 21_797_672}  # torchvision's published counts, 1000-class fc included


def conv(cin, cout, k, bias=False):
    return cin * cout * k * k + (cout if bias else 0)


def resnet(depth, cin):
    return TV_RESNET[depth] - (512 * 1000 + 1000) + conv(cin - 3, 64, 7)


def cbr(cin, cout, k=3):
    return conv(cin, cout, k) + 2 * cout


def expected_params(spec, encoder_depth, decoder_width, in_size, out_size, C=3, F=16):
    w = decoder_width
    if not spec.polarised:
        encoders, fusions, n_enc = resnet(encoder_depth, C), 0, 1
    elif spec.joint:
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


@pytest.mark.parametrize("size", list(SIZES), ids=["paper", "reduced"])
@pytest.mark.parametrize("name", list(COMPOSITIONS))
def test_parameter_counts(name, size):
    model, overrides, spec = COMPOSITIONS[name]
    cfg = _config(model, (f"model/size={size}", *overrides))
    with torch.device("meta"):  # counts without allocating or initialising 60 M weights
        net = instantiate_config(cfg)
    assert sum(p.numel() for p in net.parameters()) == expected_params(spec, **SIZES[size])


def test_documented_parameter_counts():
    # the figures docs/models.md quotes
    with torch.device("meta"):
        counts = {
            name: sum(p.numel() for p in build(size=(f"model/size={size}",)).parameters())
            for name, size in (("paper", "paper"), ("reduced", "cpu"))
        }
    assert counts == {"paper": 59_581_920, "reduced": 28_205_408}


def test_encoders_per_composition():
    with torch.device("meta"):
        got = {name: sorted(composition(name, ("model/size=cpu",)).encoders) for name in COMPOSITIONS}
    assert got["pppnet"] == ["physical", "polar"]
    assert got["concat"] == got["polar_rgb/concat"] == got["polar_rgb_normals/concat"] == ["joint"]
    assert got["polar_rgb"] == got["polar_rgb_normals"] == ["polar"]
    assert got["rgb"] == ["rgb"]


# ---- forward shapes, gradients ----


@pytest.fixture(scope="module")
def tiny_full():
    """One tiny full model in eval mode, shared by the tests that only read it."""
    torch.manual_seed(0)
    return build().eval()


@pytest.fixture(scope="module")
def tiny_orthographic():
    """The tiny full model with orthographic priors (zenith measured from the optical axis)."""
    torch.manual_seed(0)
    return build("pppnet", "++model.priors.projection=orthographic").eval()


def roi_camera(B=2, S=64, f=80.0):
    return torch.tensor([[f, 0.0, (S - 1) / 2], [0.0, f, (S - 1) / 2], [0.0, 0.0, 1.0]]).expand(B, 3, 3)


def inputs(B=2, S=64, s=16, C=3, seed=0, coord_channels=2):
    g = torch.Generator().manual_seed(seed)
    return {
        "quad": torch.rand(B, 4, C, S, S, generator=g),
        "eta": torch.full((B,), 1.5),
        "coords2d": torch.rand(B, coord_channels, s, s, generator=g),
        "extents": torch.full((B, 3), 0.1),
        "K_roi": roi_camera(B, S),
    }


def check_output(out, B, s, normals):
    assert isinstance(out, PoseOutput)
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


@pytest.mark.parametrize("name", list(COMPOSITIONS))
def test_forward_shapes_and_gradients_reach_every_parameter(name):
    torch.manual_seed(0)
    net = composition(name)
    assert net.predicts_normals == COMPOSITIONS[name][2].normals and net.predicts_pose
    out = net(inputs())
    check_output(out, 2, 16, COMPOSITIONS[name][2].normals)
    loss = out.mask_logits.mean() + out.nocs.mean() + out.rot6d.pow(2).mean() + out.site.mean()
    if out.normals is not None:
        loss = loss + out.normals[:, 2].mean()
    loss.backward()
    dead = [n for n, p in net.named_parameters() if p.grad is None or not torch.any(p.grad != 0)]
    assert dead == []


@pytest.mark.parametrize("name", ["pppnet", "concat"])
def test_paper_width_and_depth_at_tiny_input(name):
    net = composition(name, ("model/size=paper", "model_size.in_size=64", "model_size.out_size=16")).eval()
    with torch.no_grad():
        check_output(net(inputs(B=1)), 1, 16, True)


def test_reduced_config_at_its_size_and_mono_camera():
    net = build("pppnet", "model.image_channels=1", size=("model/size=cpu",)).eval()
    with torch.no_grad():
        check_output(net(inputs(B=1, S=128, s=32, C=1)), 1, 32, True)


def test_out_size_half_of_input_and_other_coord_channels():
    net = build("pppnet", "model_size.out_size=32", "model.coord_channels=3").eval()
    with torch.no_grad():
        check_output(net(inputs(s=32, coord_channels=3)), 2, 32, True)


def test_rgb_variant_sees_only_the_mean_image():
    torch.manual_seed(0)
    net = composition("rgb").eval()
    batch = inputs()
    # same mean image, different polarisation: identical outputs
    delta = torch.rand(2, 1, 3, 64, 64) * 0.1
    swap = {**batch, "quad": batch["quad"] + torch.cat([delta, -delta, delta, -delta], 1)}
    with torch.no_grad():
        a, b = net(batch), net(swap)
    torch.testing.assert_close(a.nocs, b.nocs, atol=1e-5, rtol=1e-5)
    polar = composition("polar_rgb").eval()
    with torch.no_grad():
        assert not torch.allclose(polar(batch).nocs, polar(swap).nocs, atol=1e-4)


def test_pnp_input_channels_follow_the_normals_head(tiny_full):
    batch = inputs()
    for net, channels in ((composition("polar_rgb").eval(), 5), (tiny_full, 8)):
        assert net.pnp.in_channels == channels
        with torch.no_grad():
            maps = net.maps(batch)
        x = net.pnp_input(maps, batch["coords2d"])
        torch.testing.assert_close(x[:, :3], maps.nocs)
        torch.testing.assert_close(x[:, -2:], batch["coords2d"])


@pytest.mark.parametrize("mode", ["mul", "concat"])
def test_pnp_input_mask_attention(mode):
    torch.manual_seed(0)
    batch = inputs()
    coords = batch["coords2d"]
    net = build("pppnet", f"model.mask_attention={mode}").eval()
    with torch.no_grad():
        maps = net.maps(batch)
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
        out = net(batch)
    assert out.R_allo.shape == (batch["quad"].shape[0], 3, 3)


def test_pnp_grad_scales_only_the_pose_gradient_reaching_the_maps():
    batch = {k: v.double() for k, v in inputs().items()}
    grads, outs = {}, {}
    for factor in (1.0, 0.25, 0.0):
        torch.manual_seed(0)
        net = build("pppnet", f"model.pnp_grad={factor}").double()
        out = net(batch)
        (out.R_allo.sum() + out.site.square().sum()).backward()
        outs[factor] = fields(out)
        grads[factor] = {n: p.grad.clone() for n, p in net.named_parameters() if p.grad is not None}
    for factor in (0.25, 0.0):
        assert outs[factor].keys() == outs[1.0].keys()
        for name, a in outs[factor].items():
            assert torch.equal(a, outs[1.0][name]), name  # the forward pass is unchanged, bit for bit
        for name, g in grads[1.0].items():
            expected = g if name.startswith("pnp.") else factor * g
            torch.testing.assert_close(grads[factor].get(name, torch.zeros_like(g)), expected, msg=name)
    assert any(g.abs().sum() > 0 for n, g in grads[1.0].items() if n.startswith("decoder."))


def test_mask_attention_rejects_unknown_mode():
    with pytest.raises(ValueError, match="mask_attention"):
        build("pppnet", "model.mask_attention=add")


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


def test_perspective_priors_recover_sphere_normals_orthographic_do_not(tiny_full, tiny_orthographic):
    K, quad, normals, hit, rays = sphere_scene()
    # the priors have no weights: float64 input stays float64
    zenith = torch.rad2deg(torch.acos((-normals * rays).sum(1, keepdim=True)))
    valid = (hit & (zenith > 15) & (zenith < 70))[:, 0]
    assert valid.sum() > 300
    eta = torch.tensor([1.5], dtype=torch.float64)
    persp = tiny_full.compute_priors(quad, eta, K)
    ortho = tiny_orthographic.compute_priors(quad, eta, K)
    err_p = ambiguity_aware_error(persp.normals_diffuse, normals, rays)[valid]
    err_o = ambiguity_aware_error(ortho.normals_diffuse, normals, rays)[valid]
    assert err_p.median() < 0.1 and err_p.max() < 1.0
    assert err_o.median() > 2.0
    # the network wires exactly PolarPriors(view_directions(K_roi, S, S))
    ref = PolarPriors()(quad, 1.5, view_directions(K, 64, 64))
    torch.testing.assert_close(persp.normals, ref.normals)


def test_forward_uses_k_roi(tiny_full, tiny_orthographic):
    batch = inputs()
    wide = {**batch, "K_roi": roi_camera(f=40.0)}
    with torch.no_grad():
        a, b = tiny_full(batch), tiny_full(wide)
        c, d = tiny_orthographic(batch), tiny_orthographic(wide)
    assert not torch.allclose(a.nocs, b.nocs, atol=1e-4)
    torch.testing.assert_close(c.nocs, d.nocs, atol=0, rtol=0)  # orthographic priors ignore the ROI camera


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
    out = PoseOutput(
        mask_logits=torch.zeros(B, 1, 16, 16),
        nocs=torch.zeros(B, 3, 16, 16),
        rot6d=matrix_to_rot6d(R_allo),
        R_allo=R_allo,
        site=site,
    )
    R_dec, t_dec = net.decode_pose(out, K, roi_center, roi_size)
    torch.testing.assert_close(R_dec, R, atol=1e-5, rtol=0)
    torch.testing.assert_close(t_dec, t, atol=1e-5, rtol=0)


def test_without_a_pnp_head_the_maps_come_alone_and_decode_pose_says_why():
    torch.manual_seed(0)
    net = build("pppnet", "model.pnp=null").eval()
    assert net.pnp is None and not net.predicts_pose and net.predicts_normals
    batch = inputs()
    with torch.no_grad():
        out = net(batch)
        maps = net.maps(batch)
    assert (out.rot6d, out.R_allo, out.site) == (None, None, None)
    torch.testing.assert_close(out.nocs, maps.nocs)
    K, centre, side = torch.eye(3).expand(2, 3, 3), torch.zeros(2, 2), torch.ones(2)
    with pytest.raises(ValueError, match="no learned PnP head.*RANSAC-PnP"):
        net.decode_pose(out, K, centre, side)


# ---- bf16 + channels_last inference ----


def test_infer_matches_forward():
    torch.manual_seed(0)
    net = build().eval()
    x = inputs()
    with torch.no_grad():
        ref = net(x)
    exact = net.infer(x, bf16=False, channels_last=False)
    for name, a in fields(ref).items():
        torch.testing.assert_close(a, fields(exact)[name], msg=name)
    fast = net.infer(x, bf16=True)  # bf16 trunk, channels-last weights
    assert net.encoders["polar"].conv1.weight.is_contiguous(memory_format=torch.channels_last)
    assert all(t.dtype == torch.float32 for t in fields(fast).values())
    assert (fast.nocs - ref.nocs).abs().max() < 0.05
    assert (fast.normals - ref.normals).abs().max() < 0.1
    # channels-last weights change nothing in float32
    with torch.no_grad():
        torch.testing.assert_close(net(x).nocs, ref.nocs, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("native", [False, True])
def test_infer_uses_bf16_by_default_only_where_native(monkeypatch, native):
    import pppkit.models.pppnet as pppnet_module

    monkeypatch.setattr(pppnet_module, "cpu_has_native_bf16", lambda: native)
    torch.manual_seed(0)
    net = build().eval()
    x = inputs()
    default = net.infer(x)
    explicit = net.infer(x, bf16=native)
    for name, a in fields(default).items():
        torch.testing.assert_close(a, fields(explicit)[name], msg=name)
    if not native:  # float32 trunk: forward's values
        with torch.no_grad():
            torch.testing.assert_close(default.nocs, net(x).nocs, atol=1e-5, rtol=1e-5)


def test_training_still_works_after_infer():
    net = build().eval()
    x = inputs()
    net.infer(x)
    net.train()
    out = net(x)
    (out.nocs.mean() + out.site.mean()).backward()
    assert net.encoders["polar"].conv1.weight.grad is not None


def test_infer_needs_eval_mode():
    with pytest.raises(RuntimeError, match="eval"):
        build().infer(inputs())


# ---- errors ----


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        # a composition whose blocks do not fit together is refused, naming the block
        (["model.priors=null"], r"branches\.polar\.fusion \(PolarFusion\) reads the priors"),
        (["+model.branches.polar.depth=34"], r"branches\.polar must hold exactly 'fusion' and 'encoder'"),
        (["model.branches.polar.fusion.polar_channels=3"], r"branches\.polar\.fusion\.polar_channels must be 1"),
        (["model.branches.polar.fusion.image_channels=1"], r"branches\.polar\.fusion\.image_channels is 1"),
        (["model.branches={polar: null, physical: null}"], "at least one branch"),
        (["++model.pnp.in_channels=5"], r"pnp\.in_channels: set by PPPNet"),
        (
            ["++model.branches.physical.encoder.in_channels=9"],
            r"branches\.physical\.encoder\.in_channels: set by PPPNet",
        ),
        (["++model.decoder.in_size=32"], r"decoder\.in_size: set by PPPNet"),
        (["model_size.out_size=12"], "in_size"),
        (["model.pnp_grad=-0.5"], "pnp_grad"),
    ],
)
def test_bad_configuration(overrides, match):
    with torch.device("meta"), pytest.raises(ValueError, match=match):
        build("pppnet", *overrides)


def test_a_fusion_block_instead_of_its_factory_is_refused():
    cfg = _config("pppnet", TINY)
    polar = cfg["branches"]["polar"]
    bad = {
        **cfg,
        "branches": {**cfg["branches"], "polar": {**polar, "fusion": {**polar["fusion"], "_partial_": False}}},
    }
    with pytest.raises(TypeError, match=r"branches\.polar\.fusion must be a factory"):
        instantiate_config(bad)


@torch.no_grad()
def test_bad_inputs(tiny_full):
    net = tiny_full
    batch = inputs()
    with pytest.raises(ValueError, match="quad"):
        net({**batch, "quad": batch["quad"][:, :, :, :32, :32]})
    with pytest.raises(ValueError, match="eta"):
        net({**batch, "eta": batch["eta"][:1]})
    with pytest.raises(ValueError, match="coords2d"):
        net({**batch, "coords2d": batch["coords2d"][:, :1]})
    with pytest.raises(ValueError, match="extents"):
        net({**batch, "extents": batch["extents"][:, :2]})
    with pytest.raises(ValueError, match="K_roi"):
        net({**batch, "K_roi": torch.eye(3)})
    with pytest.raises(ValueError, match=r"missing \['K_roi'\]"):
        net({k: v for k, v in batch.items() if k != "K_roi"})
    assert math.isfinite(float(net({**batch, "eta": 1.5}).site.sum()))  # a float eta is fine
