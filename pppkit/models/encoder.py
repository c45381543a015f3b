"""ResNet-18/34 encoder with torchvision-compatible parameter names, any input channel count and stage width."""

from __future__ import annotations

import re
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path

import torch
from torch import Tensor, nn

from pppkit._errors import MissingFileError

__all__ = [
    "RESNET_LAYERS",
    "BasicBlock",
    "ResNetEncoder",
    "adapt_input_conv",
    "load_pretrained_encoder",
    "read_encoder_weights",
]

#: Number of BasicBlocks per stage (He et al. 2016, Table 1).
RESNET_LAYERS: dict[int, tuple[int, int, int, int]] = {18: (2, 2, 2, 2), 34: (3, 4, 6, 3)}


class BasicBlock(nn.Module):
    """Residual block of two 3×3 convolutions (ResNet-18/34), torchvision's attribute names.

    Args:
        in_channels: input channels.
        channels: output channels.
        stride: stride of the first convolution (and of the 1×1 projection shortcut).

    Example:
        >>> block = BasicBlock(64, 128, stride=2)
        >>> block(torch.zeros(1, 64, 8, 8)).shape
        torch.Size([1, 128, 4, 4])
    """

    def __init__(self, in_channels: int, channels: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, channels, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(channels)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(channels, channels, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(channels)
        self.downsample: nn.Module | None = None
        if stride != 1 or in_channels != channels:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_channels, channels, 1, stride, bias=False), nn.BatchNorm2d(channels)
            )

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNetEncoder(nn.Module):
    """ResNet-18/34 feature pyramid with torchvision's parameter names.

    The module holds ``conv1``, ``bn1``, ``layer1`` … ``layer4`` exactly as
    ``torchvision.models.resnet18/34`` name them, so at ``width=64`` a torchvision ``state_dict``
    loads with ``strict=True``. A narrower ``width`` scales every stage (``width``, ``width``,
    ``2 width``, ``4 width``, ``8 width`` channels): ``width=32`` costs about a quarter of the
    convolution FLOPs and trains about 2.4× faster per step on a CPU at a 64×64 input, with no
    pretrained weights to load. Its classification head (``fc.weight``, ``fc.bias``) has no role in an
    encoder: those two keys are accepted and discarded on load (nothing else is). With
    ``in_channels != 3`` the first convolution has another shape; adapt a 3-channel checkpoint
    with :func:`adapt_input_conv` first.

    Args:
        depth: 18 or 34.
        in_channels: channels of the input image (any count ≥ 1).
        width: channels of the stem and of ``layer1`` (torchvision's ResNets: 64); later stages
            double it.

    Shape:
        - Input: :math:`(B, C_{in}, H, W)`.
        - Output: list of 5 features (:math:`w` = ``width``): stem :math:`(B, w, H/2, W/2)`,
          layer1 :math:`(B, w, H/4, W/4)`, layer2 :math:`(B, 2w, H/8, W/8)`, layer3
          :math:`(B, 4w, H/16, W/16)`, layer4 :math:`(B, 8w, H/32, W/32)` (sizes rounded up, as
          strided convolutions do).

    Example:
        >>> enc = ResNetEncoder(depth=18, in_channels=5)
        >>> [tuple(f.shape) for f in enc(torch.zeros(1, 5, 64, 64))]
        [(1, 64, 32, 32), (1, 64, 16, 16), (1, 128, 8, 8), (1, 256, 4, 4), (1, 512, 2, 2)]
        >>> enc.channels
        (64, 64, 128, 256, 512)
        >>> ResNetEncoder(depth=18, in_channels=5, width=32).channels
        (32, 32, 64, 128, 256)
    """

    strides: tuple[int, int, int, int, int] = (2, 4, 8, 16, 32)

    def __init__(self, depth: int = 34, in_channels: int = 3, width: int = 64) -> None:
        super().__init__()
        if depth not in RESNET_LAYERS:
            raise ValueError(f"depth must be one of {sorted(RESNET_LAYERS)}, got {depth}")
        if in_channels < 1:
            raise ValueError(f"in_channels must be >= 1, got {in_channels}")
        if width < 1:
            raise ValueError(f"width must be >= 1, got {width}")
        self.depth = depth
        self.in_channels = in_channels
        self.width = width
        self.channels: tuple[int, int, int, int, int] = (width, width, 2 * width, 4 * width, 8 * width)
        self.conv1 = nn.Conv2d(in_channels, width, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        previous = width
        for index, (blocks, channels) in enumerate(zip(RESNET_LAYERS[depth], self.channels[1:]), 1):
            stride = 1 if index == 1 else 2
            layer = [BasicBlock(previous, channels, stride)]
            layer += [BasicBlock(channels, channels) for _ in range(blocks - 1)]
            self.add_module(f"layer{index}", nn.Sequential(*layer))
            previous = channels
        self._init_weights()
        self._register_load_state_dict_pre_hook(self._drop_classifier)

    def _init_weights(self) -> None:
        # torchvision's initialisation: He-normal convolutions, unit BN scale.
        for module in self.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(module, nn.BatchNorm2d):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)

    @staticmethod
    def _drop_classifier(state_dict: dict, prefix: str, *args: object) -> None:
        # Called on the (already copied) dict that load_state_dict works on; the caller's dict is untouched.
        for name in ("fc.weight", "fc.bias"):
            state_dict.pop(prefix + name, None)

    def forward(self, x: Tensor) -> list[Tensor]:
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"x must be (B, {self.in_channels}, H, W), got {tuple(x.shape)}")
        stem = self.relu(self.bn1(self.conv1(x)))
        f1 = self.layer1(self.maxpool(stem))
        f2 = self.layer2(f1)
        f3 = self.layer3(f2)
        f4 = self.layer4(f3)
        return [stem, f1, f2, f3, f4]


def adapt_input_conv(
    state_dict: dict[str, Tensor], in_channels: int, key: str = "conv1.weight"
) -> OrderedDict[str, Tensor]:
    """Adapt a checkpoint's first convolution to another input channel count.

    The RGB filters are averaged over their input channels and repeated ``in_channels`` times,
    scaled by ``3 / in_channels`` so that an input with all channels equal to the mean of an RGB
    image gives the original response. Returns a new dict; the input is not modified.

    Args:
        state_dict: checkpoint holding ``key`` of shape :math:`(O, C, k, k)`.
        in_channels: the new input channel count.
        key: name of the first convolution's weight.

    Returns:
        A copy of ``state_dict`` with ``key`` of shape :math:`(O, in\\_channels, k, k)`.

    Example:
        >>> sd = {"conv1.weight": torch.ones(64, 3, 7, 7)}
        >>> adapt_input_conv(sd, 6)["conv1.weight"].shape
        torch.Size([64, 6, 7, 7])
        >>> float(adapt_input_conv(sd, 6)["conv1.weight"].sum(1)[0, 0, 0])
        3.0
    """
    if key not in state_dict:
        raise ValueError(f"state_dict has no key {key!r}")
    weight = state_dict[key]
    if weight.ndim != 4:
        raise ValueError(f"state_dict[{key!r}] must be (O, C, k, k), got {tuple(weight.shape)}")
    out = OrderedDict(state_dict)
    mean = weight.mean(dim=1, keepdim=True)
    out[key] = mean.expand(-1, in_channels, -1, -1) * (weight.shape[1] / in_channels)
    return out


def _blocks_per_stage(state_dict: Mapping[str, Tensor]) -> tuple[int, ...]:
    """Blocks of each of the four stages that a ResNet state_dict holds (0 for a missing stage)."""
    counts = [0, 0, 0, 0]
    for name in state_dict:
        match = re.match(r"layer([1-4])\.(\d+)\.", name)
        if match:
            stage = int(match.group(1)) - 1
            counts[stage] = max(counts[stage], int(match.group(2)) + 1)
    return tuple(counts)


def load_pretrained_encoder(
    encoder: ResNetEncoder, state_dict: Mapping[str, Tensor], source: str = "state_dict"
) -> None:
    """Load a torchvision ResNet-18/34 ``state_dict`` into ``encoder`` (in place), all keys checked.

    The first convolution is adapted to the encoder's input channels with :func:`adapt_input_conv`
    where they differ from the checkpoint's; the classifier (``fc.*``) is dropped. Anything else
    must match exactly: the depth, every key and every shape.

    Args:
        encoder: the encoder to fill.
        state_dict: ``torchvision.models.resnet18/34(...).state_dict()`` (plain names, no prefix).
        source: how to name the weights in error messages (e.g. the file).

    Raises:
        ValueError: another depth, missing or unexpected keys, or a shape mismatch (the message
            names them).

    Example:
        >>> tv = ResNetEncoder(18, 3).state_dict()   # stands in for torchvision's resnet18 weights
        >>> enc = ResNetEncoder(18, in_channels=16)
        >>> load_pretrained_encoder(enc, tv)
        >>> torch.equal(enc.layer4[1].conv2.weight, tv["layer4.1.conv2.weight"])
        True
    """
    if not isinstance(state_dict, Mapping) or not all(isinstance(v, Tensor) for v in state_dict.values()):
        raise ValueError(f"{source}: expected a state_dict (parameter name -> tensor)")
    blocks = _blocks_per_stage(state_dict)
    depth = next((d for d, layers in RESNET_LAYERS.items() if layers == blocks), None)
    if depth is not None and depth != encoder.depth:
        raise ValueError(
            f"{source}: holds a ResNet-{depth}, the encoder is a ResNet-{encoder.depth} (set model_size.encoder_depth={depth})"
        )
    own = encoder.state_dict()
    weights = {k: v for k, v in state_dict.items() if not k.startswith("fc.")}
    missing = sorted(set(own) - set(weights))
    unexpected = sorted(set(weights) - set(own))
    if missing or unexpected:
        hint = (
            " (a prefixed or wrapped checkpoint? save torchvision's model.state_dict())"
            if missing and unexpected
            else ""
        )
        raise ValueError(
            f"{source}: not a torchvision ResNet-{encoder.depth} state_dict: {len(missing)} missing keys {missing[:4]}, "
            f"{len(unexpected)} unexpected keys {unexpected[:4]}{hint}"
        )
    if weights["conv1.weight"].ndim == 4 and weights["conv1.weight"].shape[1] != encoder.in_channels:
        weights = adapt_input_conv(weights, encoder.in_channels)
    wrong = [f"{k} {tuple(v.shape)} vs {tuple(own[k].shape)}" for k, v in weights.items() if v.shape != own[k].shape]
    if wrong:
        raise ValueError(f"{source}: shapes differ from the encoder's: {wrong[:4]}")
    encoder.load_state_dict(weights, strict=True)


def read_encoder_weights(path: str | Path) -> dict[str, Tensor]:
    """Read a saved torchvision ResNet ``state_dict`` (``torch.save(model.state_dict(), path)``) safely.

    Args:
        path: the file (loaded with ``torch.load(weights_only=True)``).

    Returns:
        The state_dict.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file holds something else than a state_dict.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"encoder_weights: no file {path}")
    loaded = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(loaded, Mapping) or not all(isinstance(v, Tensor) for v in loaded.values()):
        raise ValueError(
            f"encoder_weights: {path} does not hold a state_dict (name -> tensor); save model.state_dict()"
        )
    return dict(loaded)
