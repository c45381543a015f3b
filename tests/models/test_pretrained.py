"""Pretrained encoders: a torchvision ResNet state_dict file lands in every encoder of PPP-Net."""

from __future__ import annotations

import importlib.util
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import torch

from pppkit.apps.compose import model_config
from pppkit.config import instantiate_config
from pppkit.models import PPPNet, ResNetEncoder, adapt_input_conv, load_pretrained_encoder, read_encoder_weights

_spec = importlib.util.spec_from_file_location("_encoder_tests", Path(__file__).with_name("test_encoder.py"))
_encoder_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_encoder_tests)
fake_checkpoint = _encoder_tests.fake_checkpoint  # torchvision's key list and shapes, distinct values

TINY = (
    "model/size=tiny",
    "model_size.decoder_width=16",
    "model_size.in_size=32",
    "model_size.out_size=8",
    "model_size.pnp.hidden=16",
    "model_size.pnp.fc_dims=[16]",
    "model_size.pnp.num_groups=4",
)


@cache
def tiny_config(model: str = "pppnet") -> dict[str, Any]:
    return model_config(model, TINY)  # Hydra composes once per model for the module


def tiny(model: str = "pppnet", encoder_weights: str | Path | None = None) -> PPPNet:
    return instantiate_config(
        {**tiny_config(model), "encoder_weights": None if encoder_weights is None else str(encoder_weights)}
    )


def pppkit_resnet_as_torchvision(depth: int, seed: int) -> dict[str, torch.Tensor]:
    """A torchvision-format dict built with pppkit's own ResNet (random weights and BN statistics, + fc)."""
    torch.manual_seed(seed)
    enc = ResNetEncoder(depth, 3)
    state = {k: (v + torch.rand_like(v) if v.is_floating_point() else v) for k, v in enc.state_dict().items()}
    state["fc.weight"], state["fc.bias"] = torch.randn(1000, 512), torch.randn(1000)
    return state


@pytest.mark.parametrize("model", ["pppnet", "rgb"])
def test_weights_land_in_every_encoder(model, tmp_path):
    pretrained = pppkit_resnet_as_torchvision(18, seed=1)
    path = tmp_path / "resnet18.pth"
    torch.save(pretrained, path)
    net = tiny(model, encoder_weights=path)
    assert len(net.encoders) == (2 if model == "pppnet" else 1)
    for encoder in net.encoders.values():
        state = encoder.state_dict()
        for key, value in pretrained.items():
            if key.startswith("fc.") or key == "conv1.weight":
                continue
            assert torch.equal(state[key], value), key
        want = pretrained["conv1.weight"]  # the rgb variant's encoder takes 3 channels, as torchvision's
        if encoder.in_channels != 3:
            want = adapt_input_conv({"conv1.weight": want}, encoder.in_channels)["conv1.weight"]
        assert torch.equal(state["conv1.weight"], want)
    # without the file the encoders are randomly initialised (the test above can fail)
    fresh = tiny(model)
    assert not torch.equal(
        fresh.encoders[next(iter(fresh.encoders))].layer1[0].conv1.weight, pretrained["layer1.0.conv1.weight"]
    )


def test_hand_made_torchvision_dict_loads_with_adapted_first_conv():
    tv = fake_checkpoint(34)  # names and shapes of torchvision.models.resnet34().state_dict()
    enc = ResNetEncoder(34, in_channels=16)
    load_pretrained_encoder(enc, tv)
    assert torch.equal(enc.layer3[5].bn2.running_var, tv["layer3.5.bn2.running_var"])
    assert torch.equal(enc.layer2[0].downsample[0].weight, tv["layer2.0.downsample.0.weight"])
    torch.testing.assert_close(
        enc.conv1.weight, tv["conv1.weight"].mean(1, keepdim=True).expand(-1, 16, -1, -1) * 3 / 16
    )


def test_mismatches_are_named(tmp_path):
    with pytest.raises(ValueError, match="holds a ResNet-34, the encoder is a ResNet-18"):
        load_pretrained_encoder(ResNetEncoder(18, 3), fake_checkpoint(34))
    partial = fake_checkpoint(18)
    del partial["layer4.1.bn2.weight"]
    with pytest.raises(ValueError, match=r"1 missing keys \['layer4.1.bn2.weight'\]"):
        load_pretrained_encoder(ResNetEncoder(18, 3), partial)
    wrapped = {f"module.{k}": v for k, v in fake_checkpoint(18).items()}
    with pytest.raises(ValueError, match="prefixed or wrapped"):
        load_pretrained_encoder(ResNetEncoder(18, 3), wrapped)
    bad = fake_checkpoint(18)
    bad["layer1.0.conv1.weight"] = torch.zeros(64, 64, 1, 1)
    with pytest.raises(ValueError, match="shapes differ.*layer1.0.conv1.weight"):
        load_pretrained_encoder(ResNetEncoder(18, 3), bad)
    with pytest.raises(FileNotFoundError, match="encoder_weights"):
        tiny(encoder_weights=tmp_path / "absent.pth")
    torch.save({"state_dict": fake_checkpoint(18), "epoch": 3}, tmp_path / "wrapped.ckpt")
    with pytest.raises(ValueError, match="does not hold a state_dict"):
        read_encoder_weights(tmp_path / "wrapped.ckpt")


def test_checkpoint_rebuild_does_not_need_the_pretrained_file(tmp_path):
    from pppkit.inference.checkpoint import net_from_checkpoint

    path = tmp_path / "resnet18.pth"
    torch.save(pppkit_resnet_as_torchvision(18, seed=2), path)
    net = tiny(encoder_weights=path)
    ckpt = {
        "state_dict": {f"net.{k}": v for k, v in net.state_dict().items()},
        "hyper_parameters": {"model": {**tiny_config(), "encoder_weights": str(path)}},
    }
    path.unlink()  # another machine: the file is gone, the checkpoint has the weights
    rebuilt = net_from_checkpoint(ckpt)
    for k, v in net.state_dict().items():
        assert torch.equal(rebuilt.state_dict()[k], v), k
