"""A pose model of one's own, outside pppkit: pppkit's priors and heads around a small encoder of its own.

``PolarPriors`` → a three-stage convolutional encoder (this module's) → ``SkipDecoder`` →
``GeometryHeads`` → ``PatchPnP``. Subclassing :class:`pppkit.models.PoseModel` is all pppkit needs
to train, evaluate, export and serve it (docs/models.md, "Bring your own model").
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn

from pppkit.models import GeometryHeads, PoseModel, PoseOutput, SkipDecoder, encode_aolp
from pppkit.pnp import PatchPnP
from pppkit.polar import PolarPriors, view_directions


class TinyEncoder(nn.Module):
    """Three stride-2 stages, then two more: a five-level pyramid as SkipDecoder expects (strides 2 ... 32)."""

    def __init__(self, in_channels: int, width: int = 16) -> None:
        super().__init__()
        self.channels = [width * 2 ** min(i, 3) for i in range(5)]
        stages, c = [], in_channels
        for out in self.channels:
            stages.append(nn.Sequential(nn.Conv2d(c, out, 3, 2, 1), nn.BatchNorm2d(out), nn.ReLU()))
            c = out
        self.stages = nn.ModuleList(stages)

    def forward(self, x: Tensor) -> list[Tensor]:
        pyramid = []
        for stage in self.stages:
            x = stage(x)
            pyramid.append(x)
        return pyramid


class PolarNet(PoseModel):
    """Images + AOLP + DOLP + the three prior normal maps, stacked into one small encoder."""

    def __init__(self, in_size: int, out_size: int, width: int = 16, decoder_width: int = 32) -> None:
        super().__init__(in_size, out_size)
        self.priors = PolarPriors()
        self.encoder = TinyEncoder(4 * 3 + 2 + 1 + 9, width)
        self.decoder = SkipDecoder([self.encoder.channels], in_size, out_size, decoder_width)
        self.heads = GeometryHeads(decoder_width)
        self.pnp = PatchPnP(in_channels=3 + 3 + 2, in_size=out_size, hidden=32, fc_dims=(64,), num_groups=8)

    def maps(self, batch: Mapping[str, Tensor]) -> PoseOutput:
        quad = batch["quad"]
        p = self.priors(quad, batch["eta"], view_directions(batch["K_roi"], self.in_size, self.in_size))
        x = torch.cat([quad.flatten(1, 2), encode_aolp(p.aolp), p.dolp, p.normals], dim=1)
        g = self.heads(self.decoder([self.encoder(x)]))
        return PoseOutput(mask_logits=g.mask_logits, nocs=g.nocs, normals=g.normals, priors=p)

    def head(self, maps: PoseOutput, batch: Mapping[str, Tensor]) -> PoseOutput:
        pose = self.pnp(torch.cat([maps.nocs, maps.normals, batch["coords2d"]], dim=1), batch["extents"])
        return maps._replace(rot6d=pose.rot6d, R_allo=pose.R_allo, site=pose.site)
