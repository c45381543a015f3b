"""Input blocks of PPP-Net: from the quadruplet and its priors to one encoder's input.

Every input block has the same contract, so a model composes any of them with any encoder:
``forward(quad, priors)`` maps the :math:`(B, 4, C, S, S)` quadruplet and its
:class:`~pppkit.polar.PolarPriorsResult` (None when the model computes no priors) to a
:math:`(B, out\\_channels, S, S)` map; ``out_channels`` says its width and ``needs_priors``
whether it reads the priors.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from pppkit.polar import PolarPriorsResult

__all__ = ["ConcatInputs", "ConvBNReLU", "MeanImage", "ModalityFusion", "PolarFusion", "PriorFusion", "encode_aolp"]


class ConvBNReLU(nn.Sequential):
    """Convolution (no bias), BatchNorm, ReLU; 'same' padding for odd kernels.

    Args:
        in_channels: input channels.
        out_channels: output channels.
        kernel_size: odd kernel side.
        stride: convolution stride.

    Example:
        >>> ConvBNReLU(3, 8)(torch.zeros(2, 3, 5, 5)).shape
        torch.Size([2, 8, 5, 5])
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, stride: int = 1) -> None:
        super().__init__(
            nn.Conv2d(in_channels, out_channels, kernel_size, stride, kernel_size // 2, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
        )


def encode_aolp(aolp: Tensor) -> Tensor:
    """Continuous encoding of the π-periodic AOLP: ``cat(sin 2φ, cos 2φ)`` along channels.

    φ and φ + π are the same polarisation angle, and φ → 0⁺ and φ → π⁻ are neighbours; the raw
    angle in [0, π) has a jump there that a network would have to learn around. (sin 2φ, cos 2φ)
    is continuous and one-to-one on the circle.

    Args:
        aolp: :math:`(B, C, H, W)` angles in radians.

    Returns:
        :math:`(B, 2C, H, W)`: the C sine maps, then the C cosine maps.

    Example:
        >>> import math
        >>> a = torch.tensor([0.0, math.pi / 4, math.pi - 1e-4]).view(1, 1, 1, 3)
        >>> enc = encode_aolp(a)
        >>> enc.shape
        torch.Size([1, 2, 1, 3])
        >>> torch.allclose(enc[..., 0], enc[..., 2], atol=1e-3)  # φ → π⁻ meets φ = 0
        True
    """
    if aolp.ndim != 4:
        raise ValueError(f"aolp must be (B, C, H, W), got {tuple(aolp.shape)}")
    return torch.cat([torch.sin(2 * aolp), torch.cos(2 * aolp)], dim=1)


class ModalityFusion(nn.Module):
    """Encode several input maps with small convolutions, concatenate, fuse with a 1×1 convolution.

    Inputs come in groups; all inputs of a group share one 3×3 ConvBNReLU (e.g. the four
    polarised images share a convolution, so each angle is treated alike). The branch outputs
    are concatenated and mixed by a 1×1 ConvBNReLU into ``out_channels`` maps: the input of an
    encoder.

    Args:
        groups: ``(channels, count)`` per group: each input of the group has ``channels``
            channels, and the group holds ``count`` inputs.
        branch_channels: output channels of each branch convolution.
        out_channels: channels of the fused map.

    Shape:
        - Input: a sequence of ``sum(count)`` maps :math:`(B, C_i, H, W)`, group after group.
        - Output: :math:`(B, out\\_channels, H, W)`.

    Example:
        >>> fuse = ModalityFusion([(3, 2), (1, 1)], branch_channels=4, out_channels=8)
        >>> x = torch.rand(2, 3, 16, 16)
        >>> fuse([x, x, x[:, :1]]).shape
        torch.Size([2, 8, 16, 16])
    """

    def __init__(self, groups: Sequence[tuple[int, int]], branch_channels: int = 16, out_channels: int = 16) -> None:
        super().__init__()
        if not groups or any(c < 1 or n < 1 for c, n in groups):
            raise ValueError(f"groups must be non-empty (channels >= 1, count >= 1) pairs, got {groups}")
        self.groups = [(int(c), int(n)) for c, n in groups]
        self.branches = nn.ModuleList(ConvBNReLU(c, branch_channels) for c, _ in self.groups)
        total = branch_channels * sum(n for _, n in self.groups)
        self.fuse = ConvBNReLU(total, out_channels, kernel_size=1)
        self.out_channels = out_channels

    def forward(self, inputs: Sequence[Tensor]) -> Tensor:
        expected = sum(n for _, n in self.groups)
        if len(inputs) != expected:
            raise ValueError(f"inputs must hold {expected} maps, got {len(inputs)}")
        features, index = [], 0
        for branch, (channels, count) in zip(self.branches, self.groups):
            for x in inputs[index : index + count]:
                if x.ndim != 4 or x.shape[1] != channels:
                    raise ValueError(f"inputs[{index}] must be (B, {channels}, H, W), got {tuple(x.shape)}")
                features.append(branch(x))
                index += 1
        return self.fuse(torch.cat(features, dim=1))


class PolarFusion(ModalityFusion):
    """PPP-Net's polarisation input: each polarised image through one shared conv, AOLP and DOLP convs.

    AOLP enters in the continuous (sin 2φ, cos 2φ) encoding of :func:`encode_aolp`.

    Args:
        image_channels: colour channels C of each polarised image (3 for RGB, 1 for mono).
        polar_channels: channels of the AOLP/DOLP maps (1, or C for per-channel priors).
        branch_channels: output channels of each branch convolution.
        out_channels: channels of the fused map.

    Shape:
        - quad: :math:`(B, 4, C, H, W)`; ``priors.aolp``, ``priors.dolp``: :math:`(B, C_p, H, W)`.
        - Output: :math:`(B, out\\_channels, H, W)`.

    Example:
        >>> from pppkit.polar import PolarPriors
        >>> quad = torch.rand(2, 4, 3, 16, 16)
        >>> PolarFusion(3, branch_channels=4, out_channels=8)(quad, PolarPriors()(quad, 1.5)).shape
        torch.Size([2, 8, 16, 16])
    """

    needs_priors = True

    def __init__(
        self, image_channels: int = 3, polar_channels: int = 1, branch_channels: int = 16, out_channels: int = 16
    ) -> None:
        groups = [(image_channels, 4), (2 * polar_channels, 1), (polar_channels, 1)]
        super().__init__(groups, branch_channels, out_channels)
        self.image_channels, self.polar_channels = image_channels, polar_channels

    def forward(self, quad: Tensor, priors: PolarPriorsResult) -> Tensor:  # type: ignore[override]
        if quad.ndim != 5 or quad.shape[1] != 4:
            raise ValueError(f"quad must be (B, 4, C, H, W), got {tuple(quad.shape)}")
        return super().forward([*quad.unbind(1), encode_aolp(priors.aolp), priors.dolp])


class PriorFusion(ModalityFusion):
    """PPP-Net's physical-prior input: the three prior normal maps through one shared conv, fused.

    Args:
        branch_channels: output channels of the shared normal-map convolution.
        out_channels: channels of the fused map.

    Shape:
        - quad: unused; ``priors.normals``: :math:`(B, 9, H, W)` = cat(N_d, N_s1, N_s2).
        - Output: :math:`(B, out\\_channels, H, W)`.

    Example:
        >>> from pppkit.polar import PolarPriors
        >>> quad = torch.rand(2, 4, 3, 16, 16)
        >>> PriorFusion(4, 8)(quad, PolarPriors()(quad, 1.5)).shape
        torch.Size([2, 8, 16, 16])
    """

    needs_priors = True

    def __init__(self, branch_channels: int = 16, out_channels: int = 16) -> None:
        super().__init__([(3, 3)], branch_channels, out_channels)

    def forward(self, quad: Tensor, priors: PolarPriorsResult) -> Tensor:  # type: ignore[override]
        normals = priors.normals
        if normals.ndim != 4 or normals.shape[1] != 9:
            raise ValueError(f"priors.normals must be (B, 9, H, W), got {tuple(normals.shape)}")
        return super().forward(list(normals.split(3, dim=1)))


class MeanImage(nn.Module):
    """The RGB baseline's input: the mean of the four polarised images (an unpolarised image), no priors.

    Args:
        image_channels: colour channels C.

    Example:
        >>> MeanImage()(torch.ones(2, 4, 3, 8, 8), None).shape
        torch.Size([2, 3, 8, 8])
    """

    needs_priors = False

    def __init__(self, image_channels: int = 3) -> None:
        super().__init__()
        self.image_channels = self.out_channels = image_channels

    def forward(self, quad: Tensor, priors: PolarPriorsResult | None = None) -> Tensor:
        if quad.ndim != 5 or quad.shape[1:3] != (4, self.image_channels):
            raise ValueError(f"quad must be (B, 4, {self.image_channels}, H, W), got {tuple(quad.shape)}")
        return quad.mean(dim=1)


class ConcatInputs(nn.Module):
    """Deep-SfP-style input: the four images, AOLP (sin 2φ, cos 2φ), DOLP and the prior normals stacked.

    One encoder then sees every modality from its first convolution (the ``concat`` ablation).

    Args:
        image_channels: colour channels C of each polarised image.
        polar_channels: channels of the AOLP/DOLP maps (1, or C for per-channel priors).
        normals: also stack the nine prior normal channels.

    Example:
        >>> from pppkit.polar import PolarPriors
        >>> quad = torch.rand(2, 4, 3, 8, 8)
        >>> block = ConcatInputs()
        >>> block(quad, PolarPriors()(quad, 1.5)).shape[1] == block.out_channels == 12 + 3 + 9
        True
    """

    needs_priors = True

    def __init__(self, image_channels: int = 3, polar_channels: int = 1, normals: bool = True) -> None:
        super().__init__()
        self.image_channels, self.polar_channels, self.normals = image_channels, polar_channels, bool(normals)
        self.out_channels = 4 * image_channels + 3 * polar_channels + (9 if normals else 0)

    def forward(self, quad: Tensor, priors: PolarPriorsResult) -> Tensor:
        if quad.ndim != 5 or quad.shape[1:3] != (4, self.image_channels):
            raise ValueError(f"quad must be (B, 4, {self.image_channels}, H, W), got {tuple(quad.shape)}")
        parts = [quad.flatten(1, 2), encode_aolp(priors.aolp), priors.dolp]
        return torch.cat([*parts, priors.normals] if self.normals else parts, dim=1)
