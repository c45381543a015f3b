"""PPP-Net (Gao et al., ECCV 2022): polarisation + physical priors → mask, normals, NOCS → Patch-PnP pose."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn

from pppkit.models.decoder import GeometryHeads, GeometryMaps, SkipDecoder
from pppkit.models.encoder import ResNetEncoder, load_pretrained_encoder, read_encoder_weights
from pppkit.models.fusion import PolarFusion, PriorFusion, encode_aolp
from pppkit.pnp import PatchPnP, PatchPnPOutput
from pppkit.polar import PolarPriors, PolarPriorsResult, view_directions

__all__ = [
    "FUSIONS",
    "MASK_ATTENTIONS",
    "VARIANTS",
    "PPPNet",
    "PPPNetOutput",
    "VariantSpec",
    "cpu_has_native_bf16",
    "scale_gradient",
]


@dataclass(frozen=True)
class VariantSpec:
    """What a variant of the paper's Table 1 feeds the network and what it predicts."""

    polarised: bool  #: four polarised images + AOLP/DOLP (else the mean of the four images)
    priors: bool  #: the three physical prior normal maps N_d, N_s1, N_s2
    normals: bool  #: a normals output (fed to Patch-PnP beside NOCS)


#: The ablation variants of Table 1 (rows top to bottom).
VARIANTS: dict[str, VariantSpec] = {
    "rgb": VariantSpec(polarised=False, priors=False, normals=False),
    "polar_rgb": VariantSpec(polarised=True, priors=False, normals=False),
    "polar_rgb_normals": VariantSpec(polarised=True, priors=False, normals=True),
    "full": VariantSpec(polarised=True, priors=True, normals=True),
}
#: "dual": a dedicated encoder per modality (PPP-Net); "concat": all inputs stacked into one encoder (Deep SfP).
FUSIONS = ("dual", "concat")
#: How the predicted mask enters Patch-PnP (GDRNPP's ``MASK_ATTENTION``): not at all (PPP-Net, GDR-Net),
#: multiplying NOCS and normals (``"mul"``), or as an extra input channel (``"concat"``).
MASK_ATTENTIONS = ("none", "mul", "concat")


def cpu_has_native_bf16() -> bool:
    """Whether this CPU has bfloat16 instructions (AVX512-BF16 or AMX, Cooper/Sapphire Rapids and later).

    Without them oneDNN emulates bfloat16 (its ``jit_bf16:avx512_core`` kernels widen to float32
    around every FMA): convolutions under bfloat16 autocast then run 2-3x *slower* than in float32,
    backward passes included, so bfloat16 pays only where this returns True.

    Example:
        >>> isinstance(cpu_has_native_bf16(), bool)
        True
    """
    return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


def _warn_if_emulated_bf16(device: torch.device) -> None:
    if device.type != "cpu" or not torch.is_autocast_enabled("cpu"):
        return
    if torch.get_autocast_dtype("cpu") == torch.bfloat16 and not cpu_has_native_bf16():
        warnings.warn(
            "PPPNet under CPU bfloat16 autocast on a CPU without AVX512-BF16/AMX: oneDNN emulates bfloat16 "
            "and the convolutions run 2-3x slower than float32 (trainer.precision=32-true is faster here)",
            RuntimeWarning,
            stacklevel=3,
        )


def scale_gradient(x: Tensor, factor: float) -> Tensor:
    """``x`` unchanged in the forward pass; the gradient flowing back through it multiplied by ``factor``.

    The forward value is exactly ``x`` (``x.detach() + factor * 0``); ``factor=0`` detaches.

    Args:
        x: any tensor.
        factor: gradient factor, >= 0.

    Example:
        >>> x = torch.ones(2, requires_grad=True)
        >>> scale_gradient(3.0 * x, 0.5).sum().backward()
        >>> x.grad.tolist()
        [1.5, 1.5]
    """
    if factor < 0:
        raise ValueError(f"factor must be >= 0, got {factor}")
    if factor == 1.0 or not x.requires_grad:
        return x
    return x.detach() + factor * (x - x.detach())


class PPPNetOutput(NamedTuple):
    """PPP-Net's output.

    Attributes:
        mask_logits: :math:`(B, 1, s, s)` visible-mask logits.
        normals: :math:`(B, 3, s, s)` unit camera-frame normals, or None for variants without a normals head.
        nocs: :math:`(B, 3, s, s)` NOCS in [0, 1].
        rot6d: :math:`(B, 6)` allocentric 6D rotation (first two columns).
        R_allo: :math:`(B, 3, 3)` allocentric rotation.
        site: :math:`(B, 3)` scale-invariant translation (δx, δy, δz).
    """

    mask_logits: Tensor
    normals: Tensor | None
    nocs: Tensor
    rot6d: Tensor
    R_allo: Tensor
    site: Tensor

    @classmethod
    def from_parts(cls, maps: GeometryMaps, pose: PatchPnPOutput) -> PPPNetOutput:
        """The output of the dense maps and Patch-PnP's pose (the one place that assembles it)."""
        return cls(maps.mask_logits, maps.normals, maps.nocs, pose.rot6d, pose.R_allo, pose.site)


class PPPNet(nn.Module):
    """PPP-Net and its ablation variants, composed from pppkit's blocks.

    Layers, in order: :class:`~pppkit.polar.PolarPriors` computes intensity, AOLP, DOLP and the
    three physical prior normal maps from the raw quadruplet ROI inside the graph (perspective
    priors when ``K_roi`` is given, orthographic otherwise). With ``fusion="dual"`` the four
    polarised images pass one shared conv and are fused with an AOLP conv (AOLP encoded as
    sin 2φ, cos 2φ: it is π-periodic) and a DOLP conv into the polarisation encoder's input; the
    prior normals are fused into the physical encoder's input (:class:`PolarFusion`,
    :class:`PriorFusion`). With ``fusion="concat"`` all inputs are stacked along channels into
    one encoder. A :class:`SkipDecoder` concatenates the encoders' top features and upsamples
    with skips from all encoders to ``out_size``; :class:`GeometryHeads` predict the mask
    (logits), normals (L2-normalised) and NOCS (sigmoid). :class:`~pppkit.pnp.PatchPnP` maps
    ``cat(NOCS, normals, coords2d)`` (``cat(NOCS, coords2d)`` without normals head) to the
    allocentric 6D rotation and SITE.

    Variants (Table 1 of the paper): ``"rgb"`` (mean of the four images, no priors, NOCS only),
    ``"polar_rgb"`` (polarised images + AOLP/DOLP), ``"polar_rgb_normals"`` (+ normals output),
    ``"full"`` (+ physical priors). For ``"rgb"`` there is a single input, so both fusions build
    the same network.

    Args:
        variant: one of :data:`VARIANTS`.
        fusion: ``"dual"`` or ``"concat"``.
        encoder_depth: ResNet depth, 18 or 34.
        encoder_width: channels of the encoders' first stage (64 = torchvision's ResNets; later
            stages double it, see :class:`ResNetEncoder`).
        mask_attention: how the predicted mask enters Patch-PnP, one of :data:`MASK_ATTENTIONS`.
            The NOCS and normals losses see only the object's pixels, so outside the mask those
            maps are whatever the decoder makes of the background; ``"mul"`` weights them by the
            predicted mask probability, ``"concat"`` appends it as a channel.
        decoder_width: channels of the decoder convolutions.
        in_size: ROI side S of the input quadruplet.
        out_size: side s of the dense outputs and of Patch-PnP's input.
        coord_channels: channels of ``coords2d``.
        patch_pnp: extra keyword arguments of :class:`~pppkit.pnp.PatchPnP` (its ``in_channels``
            and ``in_size`` follow from the network).
        image_channels: colour channels C of the quadruplet (3 RGB, 1 mono).
        fusion_channels: channels of each fusion branch and of the fused encoder inputs.
        priors: keyword arguments of :class:`~pppkit.polar.PolarPriors`.
        pnp_grad: factor on the gradient the pose loss sends through Patch-PnP's input back into
            the dense maps and the trunk (:func:`scale_gradient`). 1: end to end, as the paper;
            0: the maps learn from their own losses only. A pose-loss weight raised to train the
            head faster (``PoseLoss(w_rot=3)``) with ``pnp_grad=1/3`` leaves the trunk the pose
            gradient it had at ``w_rot=1``, so the NOCS keep their meaning as correspondences.
        encoder_weights: a file holding a torchvision ResNet-18/34 ``state_dict`` (ImageNet, as the
            paper initialises): loaded into every encoder, the first convolution adapted to each
            encoder's input channels (:func:`~pppkit.models.load_pretrained_encoder`). None: random
            initialisation. Only construction reads it; a checkpoint carries the trained weights.
        channels_last: keep the 4-D weights, and so the activations and gradients of every
            convolution, in the channels-last (NHWC) layout. oneDNN's CPU convolutions compute in
            NHWC or blocked layouts: in NCHW every convolution reorders its input, output and
            gradients (about 530 reorders per training step at the demo size, a fifth of the
            step in float32; in bfloat16 NCHW also falls onto slow emulated kernels). Values are
            unchanged. A submodule assigned after construction keeps its own layout: call
            ``net.to(memory_format=torch.channels_last)`` again.

    Paper size (default): ResNet-34, 256 → 64, width 256. Reduced CPU size: ``encoder_depth=18,
    in_size=128, out_size=32, decoder_width=128``.

    Example:
        >>> net = PPPNet(encoder_depth=18, decoder_width=16, in_size=64, out_size=16,
        ...              patch_pnp=dict(hidden=16, fc_dims=(32, 16), num_groups=4)).eval()
        >>> out = net(torch.rand(2, 4, 3, 64, 64), torch.full((2,), 1.5),
        ...           torch.rand(2, 2, 16, 16), torch.full((2, 3), 0.1))
        >>> out.mask_logits.shape, out.normals.shape, out.nocs.shape, out.R_allo.shape, out.site.shape
        (torch.Size([2, 1, 16, 16]), torch.Size([2, 3, 16, 16]), torch.Size([2, 3, 16, 16]), torch.Size([2, 3, 3]), torch.Size([2, 3]))
    """

    def __init__(
        self,
        variant: str = "full",
        fusion: str = "dual",
        encoder_depth: int = 34,
        decoder_width: int = 256,
        in_size: int = 256,
        out_size: int = 64,
        coord_channels: int = 2,
        patch_pnp: dict[str, Any] | None = None,
        *,
        image_channels: int = 3,
        fusion_channels: int = 16,
        priors: dict[str, Any] | None = None,
        channels_last: bool = False,
        encoder_width: int = 64,
        mask_attention: str = "none",
        encoder_weights: str | Path | None = None,
        pnp_grad: float = 1.0,
    ) -> None:
        super().__init__()
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {sorted(VARIANTS)}, got {variant!r}")
        if fusion not in FUSIONS:
            raise ValueError(f"fusion must be one of {FUSIONS}, got {fusion!r}")
        if mask_attention not in MASK_ATTENTIONS:
            raise ValueError(f"mask_attention must be one of {MASK_ATTENTIONS}, got {mask_attention!r}")
        if image_channels < 1 or coord_channels < 0:
            raise ValueError(
                f"need image_channels >= 1 and coord_channels >= 0, got {image_channels}, {coord_channels}"
            )
        spec = VARIANTS[variant]
        self.variant, self.fusion, self.spec = variant, fusion, spec
        self.in_size, self.out_size = in_size, out_size
        self.image_channels, self.coord_channels = image_channels, coord_channels
        self.mask_attention = mask_attention
        if not pnp_grad >= 0.0:
            raise ValueError(f"pnp_grad must be >= 0, got {pnp_grad}")
        self.pnp_grad = float(pnp_grad)

        priors = dict(priors or {})
        self.priors = PolarPriors(**priors) if spec.polarised else None
        polar_channels = image_channels if priors.get("per_channel", False) else 1

        self.fusions = nn.ModuleDict()
        self.encoders = nn.ModuleDict()
        if not spec.polarised:
            self.encoders["rgb"] = ResNetEncoder(encoder_depth, image_channels, encoder_width)
        elif fusion == "concat":
            joint = 4 * image_channels + 3 * polar_channels + (9 if spec.priors else 0)
            self.encoders["joint"] = ResNetEncoder(encoder_depth, joint, encoder_width)
        else:
            self.fusions["polar"] = PolarFusion(image_channels, polar_channels, fusion_channels, fusion_channels)
            self.encoders["polar"] = ResNetEncoder(encoder_depth, fusion_channels, encoder_width)
            if spec.priors:
                self.fusions["physical"] = PriorFusion(fusion_channels, fusion_channels)
                self.encoders["physical"] = ResNetEncoder(encoder_depth, fusion_channels, encoder_width)

        if encoder_weights is not None:
            pretrained = read_encoder_weights(encoder_weights)
            for encoder in self.encoders.values():
                load_pretrained_encoder(encoder, pretrained, source=str(encoder_weights))

        channels = [encoder.channels for encoder in self.encoders.values()]
        self.decoder = SkipDecoder(channels, in_size, out_size, decoder_width)
        self.heads = GeometryHeads(decoder_width, normals=spec.normals)

        pnp_kwargs = dict(patch_pnp or {})
        pnp_channels = 3 + (3 if spec.normals else 0) + (1 if mask_attention == "concat" else 0) + coord_channels
        for key, value in (("in_channels", pnp_channels), ("in_size", out_size)):
            if pnp_kwargs.setdefault(key, value) != value:
                raise ValueError(f"patch_pnp[{key!r}] must be {value} for this network, got {pnp_kwargs[key]}")
        self.pnp = PatchPnP(**pnp_kwargs)
        self.channels_last = bool(channels_last)
        if self.channels_last:
            # a parameter keeps its layout through load_state_dict (copy_) and its gradients and
            # optimiser states are allocated like it, so converting once here holds for training
            self.to(memory_format=torch.channels_last)

    # -- stages (public so that the benchmark and custom models can time or reuse each one) --

    def compute_priors(
        self, quad: Tensor, eta: Tensor | float, K_roi: Tensor | None = None
    ) -> PolarPriorsResult | None:
        """Physical priors of the quadruplet ROI (None for the ``"rgb"`` variant).

        Runs outside any autocast region: the Fresnel inversion needs full precision.

        Args:
            quad: :math:`(B, 4, C, S, S)` linear polarised ROI.
            eta: refractive index, float or :math:`(B,)`.
            K_roi: :math:`(B, 3, 3)` ROI intrinsics for perspective priors, or None (orthographic).

        Returns:
            :class:`~pppkit.polar.PolarPriorsResult` or None.
        """
        if self.priors is None:
            return None
        with torch.autocast(device_type=quad.device.type, enabled=False):
            rays = None if K_roi is None else view_directions(K_roi, quad.shape[-2], quad.shape[-1])
            return self.priors(quad, eta, rays)

    def encode(self, quad: Tensor, priors: PolarPriorsResult | None) -> list[list[Tensor]]:
        """Fuse the inputs and run the encoders; one feature pyramid per encoder."""
        if priors is None:
            return [self.encoders["rgb"](quad.mean(dim=1))]
        if self.fusion == "concat":
            parts = [quad.flatten(1, 2), encode_aolp(priors.aolp), priors.dolp]
            if self.spec.priors:
                parts.append(priors.normals)
            return [self.encoders["joint"](torch.cat(parts, dim=1))]
        inputs = {"polar": self.fusions["polar"](quad, priors.aolp, priors.dolp)}
        if self.spec.priors:
            inputs["physical"] = self.fusions["physical"](priors.normals)
        return [self.encoders[name](x) for name, x in inputs.items()]

    def decode(self, pyramids: list[list[Tensor]]) -> GeometryMaps:
        """Decoder and dense heads: mask logits, normals (or None), NOCS."""
        return self.heads(self.decoder(pyramids))

    def pnp_input(self, maps: GeometryMaps, coords2d: Tensor) -> Tensor:
        """Patch-PnP's input ``cat(NOCS, normals, [mask], coords2d)`` (normals only where predicted).

        With ``mask_attention="mul"`` NOCS and normals are multiplied by the mask probability
        ``sigmoid(mask_logits)``; with ``"concat"`` the probability is a channel before ``coords2d``.
        """
        parts = [maps.nocs] + ([maps.normals] if maps.normals is not None else [])
        if self.mask_attention != "none":
            probability = torch.sigmoid(maps.mask_logits)
            parts = [p * probability for p in parts] if self.mask_attention == "mul" else [*parts, probability]
        return torch.cat([*parts, coords2d.to(maps.nocs.dtype)], dim=1)

    def forward(
        self,
        quad: Tensor,
        eta: Tensor | float,
        coords2d: Tensor,
        extents: Tensor,
        K_roi: Tensor | None = None,
        *,
        pnp_maps: Callable[[GeometryMaps], GeometryMaps] | None = None,
    ) -> PPPNetOutput:
        """Predict mask, normals, NOCS and the allocentric pose of each ROI.

        Args:
            quad: :math:`(B, 4, C, S, S)` polarised ROI (0, 45, 90, 135°), linear, ≥ 0.
            eta: :math:`(B,)` refractive index (or a float).
            coords2d: :math:`(B, coord\\_channels, s, s)` 2D coordinate map.
            extents: :math:`(B, 3)` model extents in metres.
            K_roi: :math:`(B, 3, 3)` intrinsics of the ROI for perspective priors, or None.
            pnp_maps: a function of the predicted maps whose result Patch-PnP sees instead of
                them (training curricula that mix in ground truth, see
                :func:`pppkit.training.teacher_maps`); the returned dense maps stay the predicted ones.

        Returns:
            :class:`PPPNetOutput`.
        """
        self.check_inputs(quad, eta, coords2d, extents, K_roi)
        _warn_if_emulated_bf16(quad.device)
        maps = self.decode(self.encode(quad, self.compute_priors(quad, eta, K_roi)))
        x = self.pnp_input(maps if pnp_maps is None else pnp_maps(maps), coords2d)
        pose = self.pnp(scale_gradient(x, self.pnp_grad), extents)
        return PPPNetOutput.from_parts(maps, pose)

    def infer(
        self,
        quad: Tensor,
        eta: Tensor | float,
        coords2d: Tensor,
        extents: Tensor,
        K_roi: Tensor | None = None,
        *,
        bf16: bool | None = None,
        channels_last: bool = True,
    ) -> PPPNetOutput:
        """Fast inference: fusion, encoders and decoder under bfloat16 autocast, channels-last.

        The priors, the 1×1 heads and Patch-PnP run in the input's precision (cheap, and the
        rotation's Gram–Schmidt and the SITE regression lose accuracy in bfloat16); outputs are
        in the input's dtype. ``channels_last=True`` converts the module's 4-D weights to the
        channels-last layout in place (values unchanged; :meth:`forward` and training work as
        before). Needs eval mode.

        Args:
            quad, eta, coords2d, extents, K_roi: as in :meth:`forward`.
            bf16: use bfloat16 autocast for the convolutional trunk; ``None`` (default) uses it
                where the device computes bfloat16 natively (CUDA, or a CPU for which
                :func:`cpu_has_native_bf16` holds): on other CPUs it is emulated and slower.
            channels_last: use the channels-last memory layout.

        Returns:
            :class:`PPPNetOutput` (inference tensors, no autograd graph).
        """
        if self.training:
            raise RuntimeError("PPPNet.infer needs eval mode: call .eval() first")
        self.check_inputs(quad, eta, coords2d, extents, K_roi)
        if channels_last:
            # Outside inference mode: converted parameters must stay ordinary tensors for later training.
            self.to(memory_format=torch.channels_last)
        if bf16 is None:
            bf16 = quad.device.type == "cuda" or (quad.device.type == "cpu" and cpu_has_native_bf16())
        with torch.inference_mode():
            priors = self.compute_priors(quad, eta, K_roi)
            with torch.autocast(device_type=quad.device.type, dtype=torch.bfloat16, enabled=bf16):
                features = self.decoder(self.encode(quad, priors))
            maps = self.heads(features.to(quad.dtype))
            pose = self.pnp(self.pnp_input(maps, coords2d), extents)
        return PPPNetOutput.from_parts(maps, pose)

    def decode_pose(self, out: PPPNetOutput, K: Tensor, roi_center: Tensor, roi_size: Tensor) -> tuple[Tensor, Tensor]:
        """Egocentric pose from the network's output and the ROI in the full image.

        Args:
            out: :class:`PPPNetOutput`.
            K: :math:`(B, 3, 3)` full-image intrinsics.
            roi_center: :math:`(B, 2)` ROI centre (u, v) in full-image pixels.
            roi_size: :math:`(B,)` ROI side in full-image pixels.

        Returns:
            ``(R (B, 3, 3), t (B, 3))`` egocentric, metres.
        """
        return self.pnp.decode(PatchPnPOutput(out.rot6d, out.R_allo, out.site), K, roi_center, roi_size, self.out_size)

    def check_inputs(
        self, quad: Tensor, eta: Tensor | float, coords2d: Tensor, extents: Tensor, K_roi: Tensor | None
    ) -> None:
        """Raise ``ValueError`` naming the argument unless the inputs of :meth:`forward` have its shapes."""
        S, s = self.in_size, self.out_size
        if quad.ndim != 5 or quad.shape[1:] != (4, self.image_channels, S, S):
            raise ValueError(f"quad must be (B, 4, {self.image_channels}, {S}, {S}), got {tuple(quad.shape)}")
        B = quad.shape[0]
        if isinstance(eta, Tensor) and eta.shape != (B,):
            raise ValueError(f"eta must be a float or ({B},), got {tuple(eta.shape)}")
        if coords2d.shape != (B, self.coord_channels, s, s):
            raise ValueError(f"coords2d must be ({B}, {self.coord_channels}, {s}, {s}), got {tuple(coords2d.shape)}")
        if extents.shape != (B, 3):
            raise ValueError(f"extents must be ({B}, 3), got {tuple(extents.shape)}")
        if K_roi is not None and K_roi.shape != (B, 3, 3):
            raise ValueError(f"K_roi must be ({B}, 3, 3), got {tuple(K_roi.shape)}")
