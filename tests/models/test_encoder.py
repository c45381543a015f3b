"""ResNetEncoder: torchvision naming (fixture), known parameter counts, pyramid shapes, loading."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from pppkit.models.encoder import ResNetEncoder, adapt_input_conv

DATA = Path(__file__).parent / "data"
CLASSIFIER = ("fc.weight", "fc.bias")
# torchvision's published parameter counts of resnet18/resnet34 (with the 1000-class fc: 512*1000 + 1000).
TORCHVISION_PARAMS = {18: 11_689_512, 34: 21_797_672}


def torchvision_keys(depth: int) -> list[tuple[str, tuple[int, ...]]]:
    rows = []
    for line in (DATA / f"torchvision_resnet{depth}_keys.txt").read_text().splitlines():
        if line.startswith("#"):
            continue
        name, shape = line.split()
        rows.append((name, () if shape == "-" else tuple(int(s) for s in shape.split("x"))))
    return rows


def fake_checkpoint(depth: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """Distinct, deterministic values per tensor (cheaper than randn for 21 M numbers)."""
    out = {}
    for i, (name, shape) in enumerate(torchvision_keys(depth)):
        if name.endswith("num_batches_tracked"):
            out[name] = torch.tensor(7 + i)
        else:
            n = torch.Size(shape).numel()
            out[name] = (torch.arange(n, dtype=torch.float32).mul_(0.618034 * (seed + 1)).remainder_(1.0) - 0.5).view(
                shape
            )
    return out


@pytest.mark.parametrize("depth", [18, 34])
def test_state_dict_keys_and_shapes_match_torchvision(depth):
    expected = [(n, s) for n, s in torchvision_keys(depth) if n not in CLASSIFIER]
    got = [(n, tuple(t.shape)) for n, t in ResNetEncoder(depth).state_dict().items()]
    assert got == expected  # same names, same order, same shapes


@pytest.mark.parametrize("depth", [18, 34])
def test_parameter_count_is_torchvision_minus_classifier(depth):
    n = sum(p.numel() for p in ResNetEncoder(depth).parameters())
    assert n == TORCHVISION_PARAMS[depth] - (512 * 1000 + 1000)


@pytest.mark.parametrize("depth", [18, 34])
def test_strict_load_of_torchvision_checkpoint(depth):
    ckpt = fake_checkpoint(depth)
    enc = ResNetEncoder(depth)
    result = enc.load_state_dict(ckpt, strict=True)
    assert not result.missing_keys and not result.unexpected_keys
    assert "fc.weight" in ckpt  # the caller's dict is not modified
    for name, value in enc.state_dict().items():
        assert torch.equal(value, ckpt[name]), name


def test_strict_load_rejects_other_unexpected_keys():
    ckpt = fake_checkpoint(18)
    ckpt["layer5.0.conv1.weight"] = torch.zeros(1)
    with pytest.raises(RuntimeError, match="layer5"):
        ResNetEncoder(18).load_state_dict(ckpt, strict=True)


def test_strict_load_rejects_missing_keys():
    ckpt = fake_checkpoint(18)
    del ckpt["layer4.1.bn2.running_var"]
    with pytest.raises(RuntimeError, match="layer4.1.bn2.running_var"):
        ResNetEncoder(18).load_state_dict(ckpt, strict=True)


def test_loaded_weights_reproduce_a_reference_stem():
    # After loading, the stem is conv1 → bn1 (eval) → relu with exactly the checkpoint's tensors.
    ckpt = fake_checkpoint(18, seed=1)
    ckpt["bn1.running_var"] = ckpt["bn1.running_var"].abs() + 0.5
    enc = ResNetEncoder(18).eval()
    enc.load_state_dict(ckpt)
    x = torch.randn(2, 3, 32, 32)
    y = torch.nn.functional.conv2d(x, ckpt["conv1.weight"], stride=2, padding=3)
    y = torch.nn.functional.batch_norm(
        y, ckpt["bn1.running_mean"], ckpt["bn1.running_var"], ckpt["bn1.weight"], ckpt["bn1.bias"]
    )
    torch.testing.assert_close(enc(x)[0], y.relu())


@pytest.mark.parametrize("in_channels", [1, 5, 22])
def test_pyramid_shapes_any_channel_count(in_channels):
    enc = ResNetEncoder(18, in_channels)
    feats = enc(torch.randn(2, in_channels, 96, 64))
    assert [tuple(f.shape) for f in feats] == [(2, c, 96 // s, 64 // s) for c, s in zip(enc.channels, enc.strides)]


@pytest.mark.parametrize("width", [16, 32])
def test_narrow_width_scales_every_stage(width):
    enc = ResNetEncoder(18, 5, width=width)
    feats = enc(torch.randn(2, 5, 64, 64))
    assert enc.channels == (width, width, 2 * width, 4 * width, 8 * width)
    assert [f.shape[1] for f in feats] == list(enc.channels)
    # the same blocks as ResNet-18: every convolution after the stem has (width / 64)**2 of its weights

    def conv_weights(e: ResNetEncoder) -> int:
        return sum(m.weight.numel() for n, m in e.named_modules() if isinstance(m, torch.nn.Conv2d) and n != "conv1")

    assert conv_weights(enc) * (64 / width) ** 2 == conv_weights(ResNetEncoder(18, 5))


def test_adapted_checkpoint_loads_for_other_channel_count():
    ckpt = adapt_input_conv(fake_checkpoint(34), 9)
    ResNetEncoder(34, in_channels=9).load_state_dict(ckpt, strict=True)
    # a 9-channel input whose channels all equal m gives the response of the RGB filter on (m, m, m)
    w3 = fake_checkpoint(34)["conv1.weight"]
    m = torch.randn(1, 1, 16, 16)
    ref = torch.nn.functional.conv2d(m.expand(-1, 3, -1, -1), w3)
    got = torch.nn.functional.conv2d(m.expand(-1, 9, -1, -1), ckpt["conv1.weight"])
    torch.testing.assert_close(got, ref, rtol=1e-4, atol=1e-4)


def test_bad_arguments():
    with pytest.raises(ValueError, match="depth"):
        ResNetEncoder(50)
    with pytest.raises(ValueError, match="in_channels"):
        ResNetEncoder(18, 0)
    with pytest.raises(ValueError, match="width"):
        ResNetEncoder(18, 3, width=0)
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        ResNetEncoder(18)(torch.zeros(1, 4, 32, 32))
    with pytest.raises(ValueError, match="conv1.weight"):
        adapt_input_conv({}, 3)
