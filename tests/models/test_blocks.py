"""Fusion, decoder and heads: shapes, AOLP encoding, weight sharing, value ranges, errors."""

from __future__ import annotations

import math

import pytest
import torch

from pppkit.models.decoder import GeometryHeads, SkipDecoder
from pppkit.models.encoder import ResNetEncoder
from pppkit.models.fusion import ConcatInputs, MeanImage, ModalityFusion, PolarFusion, PriorFusion, encode_aolp
from pppkit.polar import PolarPriorsResult


def priors_of(aolp: torch.Tensor, dolp: torch.Tensor, normals: torch.Tensor) -> PolarPriorsResult:
    """Hand-made priors: the given AOLP, DOLP and (B, 9, H, W) prior normals (intensity unused)."""
    return PolarPriorsResult(torch.zeros_like(dolp), aolp, dolp, *normals.split(normals.shape[1] // 3, dim=1))


def test_encode_aolp_is_pi_periodic_and_injective():
    phi = torch.linspace(0, math.pi, 181, dtype=torch.float64)[:-1].view(1, 1, 1, -1)
    enc = encode_aolp(phi)
    torch.testing.assert_close(encode_aolp(phi + math.pi), enc)
    # unit vectors on the circle at angle 2φ: distinct angles give distinct codes
    torch.testing.assert_close(enc.pow(2).sum(1), torch.ones(1, 1, 180, dtype=torch.float64))
    torch.testing.assert_close(torch.atan2(enc[:, 0], enc[:, 1]).remainder(2 * math.pi) / 2, phi[:, 0])


def test_polar_fusion_shares_the_image_conv_over_angles():
    torch.manual_seed(0)
    fuse = PolarFusion(3, 1, branch_channels=4, out_channels=6).eval()
    assert len(fuse.branches) == 3  # images (shared), AOLP, DOLP
    quad = torch.rand(2, 4, 3, 8, 8)
    aolp, dolp = torch.rand(2, 1, 8, 8) * math.pi, torch.rand(2, 1, 8, 8)
    priors = priors_of(aolp, dolp, torch.randn(2, 9, 8, 8))
    out = fuse(quad, priors)
    assert out.shape == (2, 6, 8, 8)
    # The reference: the same branch applied to each image, concatenated in angle order, 1×1 fuse.
    feats = [fuse.branches[0](quad[:, i]) for i in range(4)]
    feats += [fuse.branches[1](encode_aolp(aolp)), fuse.branches[2](dolp)]
    torch.testing.assert_close(out, fuse.fuse(torch.cat(feats, 1)))
    # AOLP enters π-periodically
    torch.testing.assert_close(fuse(quad, priors._replace(aolp=aolp + math.pi)), out, atol=1e-5, rtol=1e-5)


def test_prior_fusion_order_matters_and_shapes():
    torch.manual_seed(0)
    fuse = PriorFusion(4, 5).eval()
    n = torch.randn(2, 9, 8, 8)
    quad, aolp, dolp = torch.rand(2, 4, 3, 8, 8), torch.rand(2, 1, 8, 8), torch.rand(2, 1, 8, 8)
    out = fuse(quad, priors_of(aolp, dolp, n))
    assert out.shape == (2, 5, 8, 8)
    # it reads the prior normals only
    torch.testing.assert_close(fuse(torch.rand(2, 4, 3, 8, 8), priors_of(aolp + 1, dolp * 0.5, n)), out)
    swapped = torch.cat([n[:, 3:6], n[:, 0:3], n[:, 6:9]], 1)
    # each prior keeps its identity through the 1×1 fuse
    assert not torch.allclose(fuse(quad, priors_of(aolp, dolp, swapped)), out)


def test_mean_image_is_the_unpolarised_image_and_needs_no_priors():
    quad = torch.rand(2, 4, 3, 8, 8)
    block = MeanImage(3)
    assert block.out_channels == 3 and not block.needs_priors
    torch.testing.assert_close(block(quad, None), (quad[:, 0] + quad[:, 1] + quad[:, 2] + quad[:, 3]) / 4)


@pytest.mark.parametrize(("polar_channels", "normals"), [(1, True), (1, False), (3, True)])
def test_concat_inputs_stacks_every_modality_in_order(polar_channels, normals):
    quad = torch.rand(2, 4, 3, 8, 8)
    aolp = torch.rand(2, polar_channels, 8, 8) * math.pi
    dolp = torch.rand(2, polar_channels, 8, 8)
    n = torch.randn(2, 9, 8, 8)
    block = ConcatInputs(3, polar_channels, normals=normals)
    out = block(quad, priors_of(aolp, dolp, n))
    assert out.shape == (2, block.out_channels, 8, 8) and block.needs_priors
    assert block.out_channels == 12 + 3 * polar_channels + (9 if normals else 0)
    images = [quad[:, i, c] for i in range(4) for c in range(3)]  # angle-major, then colour
    want = torch.stack(images, 1)
    want = torch.cat([want, encode_aolp(aolp), dolp, *([n] if normals else [])], 1)
    torch.testing.assert_close(out, want)


def test_fusion_errors():
    with pytest.raises(ValueError, match="groups"):
        ModalityFusion([])
    with pytest.raises(ValueError, match="inputs must hold 3"):
        ModalityFusion([(3, 2), (1, 1)])([torch.zeros(1, 3, 4, 4)])
    with pytest.raises(ValueError, match=r"inputs\[2\]"):
        ModalityFusion([(3, 2), (1, 1)])([torch.zeros(1, 3, 4, 4)] * 3)
    priors = priors_of(torch.zeros(1, 1, 4, 4), torch.zeros(1, 1, 4, 4), torch.zeros(1, 9, 4, 4))
    with pytest.raises(ValueError, match="quad"):
        PolarFusion(3)(torch.zeros(1, 3, 3, 4, 4), priors)
    with pytest.raises(ValueError, match=r"priors\.normals must be \(B, 9"):
        PriorFusion()(torch.zeros(1, 4, 3, 4, 4), priors_of(priors.aolp, priors.dolp, torch.zeros(1, 6, 4, 4)))
    for block in (MeanImage(3), ConcatInputs(3)):
        with pytest.raises(ValueError, match=r"quad must be \(B, 4, 3, H, W\)"):
            block(torch.zeros(1, 4, 1, 4, 4), priors)
    with pytest.raises(ValueError, match="aolp"):
        encode_aolp(torch.zeros(4, 4))


@pytest.mark.parametrize(
    ("in_size", "out_size", "stages"), [(64, 16, 3), (128, 32, 3), (64, 32, 4), (64, 2, 0), (64, 8, 2)]
)
def test_decoder_output_size_and_skip_levels(in_size, out_size, stages):
    enc = ResNetEncoder(18, 3)
    dec = SkipDecoder([enc.channels, enc.channels], in_size, out_size, width=8)
    assert len(dec.stages) == stages
    pyr = enc(torch.randn(1, 3, in_size, in_size))
    assert dec([pyr, pyr]).shape == (1, 8, out_size, out_size)


def test_decoder_uses_skips_of_every_encoder():
    torch.manual_seed(0)
    enc = ResNetEncoder(18, 3).eval()
    dec = SkipDecoder([enc.channels, enc.channels], 64, 16, width=8).eval()
    a, b = enc(torch.randn(1, 3, 64, 64)), enc(torch.randn(1, 3, 64, 64))
    base = dec([a, b])
    for level in range(1, 5):  # levels 1..3 are skips, 4 is the top
        changed = list(b)
        changed[level] = changed[level] + 1.0
        assert not torch.allclose(dec([a, changed]), base), level


@pytest.mark.parametrize(("in_size", "out_size"), [(60, 15), (64, 64), (64, 24), (64, 0)])
def test_decoder_rejects_bad_sizes(in_size, out_size):
    with pytest.raises(ValueError, match="in_size"):
        SkipDecoder([ResNetEncoder(18).channels], in_size, out_size)


def test_heads_ranges_and_optional_normals():
    heads = GeometryHeads(4, normals=False)
    out = heads(torch.randn(2, 4, 5, 5) * 100)
    assert out.normals is None
    assert out.nocs.min() >= 0 and out.nocs.max() <= 1
    full = GeometryHeads(4)(torch.randn(2, 4, 5, 5))
    torch.testing.assert_close(full.normals.norm(dim=1), torch.ones(2, 5, 5))
