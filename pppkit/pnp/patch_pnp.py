"""Patch-PnP: the learned pose head of GDR-Net, as PPP-Net uses it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import Tensor, nn

from pppkit._checks import check_batch, check_positive_int, check_shape
from pppkit.geometry import allocentric_to_egocentric, rot6d_to_matrix, site_decode

__all__ = ["PATCH_COORDINATES", "PatchPnP", "PatchPnPOutput"]


class PatchPnPOutput(NamedTuple):
    """Outputs of :class:`PatchPnP`: ``rot6d`` (B, 6), ``R_allo`` (B, 3, 3) allocentric, ``site`` (B, 3)."""

    rot6d: Tensor
    R_allo: Tensor
    site: Tensor


#: How :class:`PatchPnP` turns NOCS into model coordinates (see its docstring).
PATCH_COORDINATES = ("normalized", "metric")


def _norm(kind: str, channels: int, num_groups: int) -> nn.Module:
    if kind == "group":
        if channels % num_groups:
            raise ValueError(f"hidden ({channels}) must be divisible by num_groups ({num_groups}) for norm='group'")
        return nn.GroupNorm(num_groups, channels)
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    if kind == "none":
        return nn.Identity()
    raise ValueError(f"norm must be 'group', 'batch' or 'none', got {kind!r}")


def _activation(kind: str) -> nn.Module:
    factories = {"relu": nn.ReLU, "leaky_relu": lambda: nn.LeakyReLU(0.1), "gelu": nn.GELU, "silu": nn.SiLU}
    if kind not in factories:
        raise ValueError(f"activation must be one of {sorted(factories)}, got {kind!r}")
    return factories[kind]()


class PatchPnP(nn.Module):
    r"""Learned PnP head: dense geometry on the ROI grid → allocentric 6D rotation + SITE.

    ``num_convs`` 3×3 stride-2 convolutions of ``hidden`` channels, each followed by the norm and the
    activation (64 → 8 for the defaults), flatten, fully connected layers ``fc_dims`` with
    LeakyReLU(0.1), then two linear outputs: 6 numbers for the allocentric rotation (see
    :func:`~pppkit.geometry.rot6d_to_matrix`) and 3 for SITE. Channels 0:3 of the input are NOCS in
    [0, 1]; the head maps them to model coordinates with the object's extents :math:`e` (a new
    tensor: the input is not modified): ``coordinates="normalized"`` (default) gives
    :math:`(2\,\mathrm{nocs} - 1)\cdot e / \max e`, the model coordinates in units of half the
    largest extent (the box's aspect kept, values in [−1, 1] like the other channels);
    ``"metric"`` gives metres, :math:`(\mathrm{nocs} - 0.5)\cdot e`. Metric coordinates are about
    a tenth of the other channels for objects of 10–20 cm, and the head learns from them far more
    slowly: trained alone on ground-truth maps of the demo teapot (600 steps, AdamW lr 5e-4), the
    median rotation error reached 14° with normalized and 54° with metric coordinates. The
    remaining channels (normals, 2D coordinates, region attention, ...) pass as they are.

    Args:
        in_channels: input channels (default 8: NOCS 3 + normals 3 + 2D coordinates 2); at least 3.
        in_size: side of the input map (64 in the paper, 32 in the reduced CPU configuration).
        hidden: channels of the convolutions.
        num_convs: number of stride-2 convolutions.
        fc_dims: widths of the fully connected layers.
        norm: ``"group"``, ``"batch"`` or ``"none"``.
        num_groups: groups of GroupNorm.
        activation: ``"relu"``, ``"leaky_relu"``, ``"gelu"`` or ``"silu"`` after each convolution.
        coordinates: ``"normalized"`` or ``"metric"`` model coordinates from the NOCS channels (above).

    Example:
        >>> head = PatchPnP(in_channels=5, in_size=32, hidden=32, num_groups=8, fc_dims=(64,))
        >>> out = head(torch.rand(2, 5, 32, 32), torch.full((2, 3), 0.1))
        >>> out.rot6d.shape, out.R_allo.shape, out.site.shape
        (torch.Size([2, 6]), torch.Size([2, 3, 3]), torch.Size([2, 3]))
    """

    def __init__(
        self,
        in_channels: int = 8,
        in_size: int = 64,
        hidden: int = 128,
        num_convs: int = 3,
        fc_dims: Sequence[int] = (1024, 256),
        norm: str = "group",
        num_groups: int = 32,
        activation: str = "relu",
        coordinates: str = "normalized",
    ) -> None:
        super().__init__()
        if coordinates not in PATCH_COORDINATES:
            raise ValueError(f"coordinates must be one of {PATCH_COORDINATES}, got {coordinates!r}")
        self.coordinates = coordinates
        if check_positive_int(in_channels, "in_channels") < 3:
            raise ValueError(f"in_channels must be >= 3 (NOCS first), got {in_channels}")
        self.in_channels = in_channels
        self.in_size = check_positive_int(in_size, "in_size")
        check_positive_int(hidden, "hidden")
        check_positive_int(num_convs, "num_convs")
        fc_dims = tuple(int(d) for d in fc_dims)  # a Hydra ListConfig works too
        if not fc_dims or min(fc_dims) <= 0:
            raise ValueError(f"fc_dims must be a non-empty sequence of positive ints, got {fc_dims}")
        layers: list[nn.Module] = []
        channels, size = in_channels, in_size
        for _ in range(num_convs):
            layers += [
                nn.Conv2d(channels, hidden, 3, stride=2, padding=1, bias=norm == "none"),
                _norm(norm, hidden, num_groups),
                _activation(activation),
            ]
            channels, size = hidden, math.ceil(size / 2)
        self.features = nn.Sequential(*layers)
        fcs: list[nn.Module] = [nn.Flatten()]
        width = channels * size * size
        for dim in fc_dims:
            fcs += [nn.Linear(width, dim), nn.LeakyReLU(0.1)]
            width = dim
        self.fc = nn.Sequential(*fcs)
        self.fc_rot = nn.Linear(width, 6)
        self.fc_site = nn.Linear(width, 3)

    def forward(self, x: Tensor, extents: Tensor) -> PatchPnPOutput:
        """Predict the allocentric rotation and SITE.

        Args:
            x: input maps of shape :math:`(B, C_{in}, s, s)` with NOCS in channels 0:3.
            extents: object extents of shape :math:`(B, 3)` (metres).

        Returns:
            :class:`PatchPnPOutput` with ``rot6d`` (B, 6), ``R_allo`` (B, 3, 3) and ``site`` (B, 3).
        """
        check_shape(x, "x", ("B", self.in_channels, self.in_size, self.in_size))
        check_shape(extents, "extents", ("B", 3))
        check_batch({"x": x, "extents": extents})
        e = extents.to(x.dtype)
        if self.coordinates == "normalized":
            model = (2.0 * x[:, :3] - 1.0) * (e / e.amax(dim=-1, keepdim=True))[:, :, None, None]
        else:
            model = (x[:, :3] - 0.5) * e[:, :, None, None]
        h = self.fc(self.features(torch.cat((model, x[:, 3:]), dim=1)))
        rot6d = self.fc_rot(h)
        return PatchPnPOutput(rot6d=rot6d, R_allo=rot6d_to_matrix(rot6d), site=self.fc_site(h))

    @staticmethod
    def decode(
        out: PatchPnPOutput, K: Tensor, roi_center: Tensor, roi_size: Tensor, out_size: int
    ) -> tuple[Tensor, Tensor]:
        """Turn head outputs into egocentric ``R`` (B, 3, 3) and ``t`` (B, 3) in the camera ``K``.

        ``out_size`` is the map side SITE was defined with (the ratio :math:`r = s_{out}/S`).
        """
        t = site_decode(out.site, K, roi_center, roi_size, out_size)
        return allocentric_to_egocentric(out.R_allo, t), t
