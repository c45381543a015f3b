"""Decoder of PPP-Net: fuse the encoders' pyramids with skips, predict mask, normals and NOCS."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pppkit.geometry.vectors import normalize_vectors
from pppkit.models.fusion import ConvBNReLU

__all__ = ["GeometryHeads", "GeometryMaps", "SkipDecoder"]


class SkipDecoder(nn.Module):
    """U-Net style decoder over one or more encoder pyramids.

    The top features of all encoders are concatenated and mixed by a 3×3 ConvBNReLU; each stage
    then upsamples ×2 (bilinear), concatenates the skip features of *every* encoder at that
    resolution and applies two 3×3 ConvBNReLU, until the map reaches ``in_size / ratio``.

    Args:
        encoder_channels: per encoder, the channels of its pyramid levels (finest first,
            e.g. ``ResNetEncoder.channels``); the strides are 2, 4, …, 2**L.
        in_size: side of the encoders' input.
        out_size: side of the output map; ``in_size / out_size`` must be a power of two between
            2 and the top stride.
        width: channels of every decoder convolution.

    Shape:
        - Input: a sequence (one per encoder) of pyramids ``[(B, C_l, in/2**(l+1), ...)]``.
        - Output: :math:`(B, width, out\\_size, out\\_size)`.

    Example:
        >>> dec = SkipDecoder([(4, 8, 16), (4, 8, 16)], in_size=32, out_size=16, width=8)
        >>> pyr = [torch.rand(1, c, 32 // 2 ** (l + 1), 32 // 2 ** (l + 1)) for l, c in enumerate((4, 8, 16))]
        >>> dec([pyr, pyr]).shape
        torch.Size([1, 8, 16, 16])
    """

    def __init__(
        self, encoder_channels: Sequence[Sequence[int]], in_size: int, out_size: int, width: int = 256
    ) -> None:
        super().__init__()
        if not encoder_channels:
            raise ValueError("encoder_channels must list at least one encoder")
        levels = {len(c) for c in encoder_channels}
        if len(levels) != 1:
            raise ValueError(f"all encoders must have the same number of levels, got {sorted(levels)}")
        num_levels = levels.pop()
        top_stride = 2**num_levels
        ratio = in_size / out_size if out_size > 0 else 0.0
        if in_size % top_stride or ratio < 2 or ratio > top_stride or not math.log2(ratio).is_integer():
            raise ValueError(
                f"need in_size divisible by {top_stride} and in_size / out_size a power of two in "
                f"[2, {top_stride}], got in_size={in_size}, out_size={out_size}"
            )
        self.in_size, self.out_size, self.width = in_size, out_size, width
        top = num_levels - 1
        self.skip_levels = list(range(top - 1, top - 1 - (num_levels - int(math.log2(ratio))), -1))
        self.top = ConvBNReLU(sum(c[top] for c in encoder_channels), width)
        self.stages = nn.ModuleList(
            nn.Sequential(ConvBNReLU(width + sum(c[level] for c in encoder_channels), width), ConvBNReLU(width, width))
            for level in self.skip_levels
        )

    def forward(self, pyramids: Sequence[Sequence[Tensor]]) -> Tensor:
        x = self.top(torch.cat([p[-1] for p in pyramids], dim=1))
        for level, stage in zip(self.skip_levels, self.stages):
            skips = [p[level] for p in pyramids]
            x = F.interpolate(x, size=skips[0].shape[-2:], mode="bilinear", align_corners=False)
            x = stage(torch.cat([x, *skips], dim=1))
        return x


class GeometryMaps(NamedTuple):
    """Dense outputs: mask logits (B, 1, s, s), unit normals (B, 3, s, s) or None, NOCS in [0, 1] (B, 3, s, s)."""

    mask_logits: Tensor
    normals: Tensor | None
    nocs: Tensor


class GeometryHeads(nn.Module):
    """1×1 heads for the mask (logits), surface normals (L2-normalised) and NOCS (sigmoid, [0, 1]).

    Args:
        in_channels: channels of the decoder features.
        normals: whether to predict normals (the variants without a normals output return None).

    Shape:
        - Input: :math:`(B, C, s, s)`.
        - Output: :class:`GeometryMaps`.

    Example:
        >>> heads = GeometryHeads(8)
        >>> out = heads(torch.randn(2, 8, 4, 4))
        >>> out.mask_logits.shape, out.normals.shape, out.nocs.shape
        (torch.Size([2, 1, 4, 4]), torch.Size([2, 3, 4, 4]), torch.Size([2, 3, 4, 4]))
        >>> torch.allclose(out.normals.norm(dim=1), torch.ones(2, 4, 4))
        True
    """

    def __init__(self, in_channels: int, normals: bool = True) -> None:
        super().__init__()
        self.mask = nn.Conv2d(in_channels, 1, 1)
        self.nocs = nn.Conv2d(in_channels, 3, 1)
        self.normals = nn.Conv2d(in_channels, 3, 1) if normals else None

    def forward(self, x: Tensor) -> GeometryMaps:
        normals = None
        if self.normals is not None:
            normals = normalize_vectors(self.normals(x), dim=1, eps=1e-6)
        return GeometryMaps(self.mask(x), normals, torch.sigmoid(self.nocs(x)))
