"""PPP-Net (Gao et al., ECCV 2022): polarisation + physical priors → mask, normals, NOCS → Patch-PnP pose."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from pathlib import Path

import torch
from torch import Tensor, nn

from pppkit.models.decoder import GeometryHeads, SkipDecoder
from pppkit.models.encoder import load_pretrained_encoder, read_encoder_weights
from pppkit.models.interface import PoseModel, PoseOutput
from pppkit.pnp import PatchPnP
from pppkit.polar import PolarPriors, PolarPriorsResult, view_directions

__all__ = ["MASK_ATTENTIONS", "PPPNet", "cpu_has_native_bf16", "scale_gradient"]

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


class PPPNet(PoseModel):
    """PPP-Net (and its ablations), composed from pppkit's blocks: a :class:`PoseModel`.

    Layers, in order: ``priors`` (:class:`~pppkit.polar.PolarPriors`: intensity, AOLP, DOLP and the
    three physical prior normal maps of the raw quadruplet ROI, inside the graph, perspective from
    ``K_roi``); one *branch* per encoder, each an input block (``fusion``) feeding an encoder —
    PPP-Net's two branches are the polarisation images + AOLP/DOLP (:class:`PolarFusion` →
    :class:`ResNetEncoder`) and the prior normals (:class:`PriorFusion` → :class:`ResNetEncoder`);
    a :class:`SkipDecoder` over the top features of all encoders with skips from each;
    :class:`GeometryHeads` (mask logits, normals, NOCS); and :class:`~pppkit.pnp.PatchPnP`, which
    maps ``cat(NOCS, normals, coords2d)`` to the allocentric 6D rotation and SITE.

    The ablations of the paper's Table 1 are other compositions (``conf/model/*.yaml``): ``rgb``
    has no priors and one branch on the mean of the four images (:class:`MeanImage`);
    ``polar_rgb`` drops the priors branch and the normals head; ``polar_rgb_normals`` keeps the
    normals head; ``concat`` stacks every input into one encoder (:class:`ConcatInputs`).

    Args:
        in_size: ROI side S of the input quadruplet.
        out_size: side s of the dense outputs and of Patch-PnP's input.
        branches: name → ``{"fusion": factory, "encoder": factory}``, in decoder order; a branch
            set to None is left out (how a composition drops one of its base's branches). Each
            branch builds its input block ``fusion()`` — it maps ``(quad, priors)`` to one
            encoder input and has ``out_channels`` and ``needs_priors`` — then its encoder
            ``encoder(in_channels=block.out_channels)``, which maps that input to a feature
            pyramid and lists its ``channels`` per level (:class:`ResNetEncoder`). Branch after
            branch, as the paper's network was built: the same seed gives the same weights.
        decoder: a factory ``decoder(encoder_channels=, in_size=, out_size=)`` →
            :class:`SkipDecoder` (with ``width``), called once the encoders exist.
        heads: a factory ``heads(in_channels=)`` → :class:`GeometryHeads`.
            The arguments PPPNet supplies to a factory must not be preset in it (a ``ValueError``
            names them): they follow from the blocks it connects.
        pnp: a factory ``pnp(in_channels, in_size)`` → :class:`~pppkit.pnp.PatchPnP`, or None (no
            learned PnP head: poses from RANSAC-PnP only).
        priors: the physical-priors layer, or None when no branch needs priors.
        image_channels: colour channels C of the quadruplet (3 RGB, 1 mono).
        coord_channels: channels of ``coords2d``.
        mask_attention: how the predicted mask enters Patch-PnP, one of :data:`MASK_ATTENTIONS`:
            not at all (the paper), multiplying NOCS and normals (``"mul"``), or as an extra input
            channel (``"concat"``). The NOCS and normals losses see only the object's pixels, so
            outside the mask those maps are whatever the decoder makes of the background.
        pnp_grad: factor on the gradient the pose loss sends through Patch-PnP's input back into
            the dense maps and the trunk (:func:`scale_gradient`). 1: end to end, as the paper;
            0: the maps learn from their own losses only. ``PoseLoss(w_rot=3)`` with
            ``pnp_grad=1/3`` trains the head faster and leaves the trunk the pose gradient it
            had at ``w_rot=1``.
        encoder_weights: a file holding a torchvision ResNet-18/34 ``state_dict`` (ImageNet, as the
            paper initialises): loaded into every :class:`ResNetEncoder`, the first convolution
            adapted to its input channels (:func:`~pppkit.models.load_pretrained_encoder`). None:
            random initialisation. Only construction reads it; a checkpoint carries the weights.
        channels_last: keep the 4-D weights, and so the activations and gradients of every
            convolution, in the channels-last (NHWC) layout. oneDNN's CPU convolutions compute in
            NHWC or blocked layouts: in NCHW every convolution reorders its input, output and
            gradients (about a fifth of a float32 training step at the demo size). Values are
            unchanged.

    Example:
        >>> from functools import partial
        >>> from pppkit.models import GeometryHeads, PolarFusion, PriorFusion, ResNetEncoder, SkipDecoder
        >>> net = PPPNet(
        ...     in_size=64, out_size=16, priors=PolarPriors(),
        ...     branches={"polar": {"fusion": PolarFusion, "encoder": partial(ResNetEncoder, 18, width=16)},
        ...               "physical": {"fusion": PriorFusion, "encoder": partial(ResNetEncoder, 18, width=16)}},
        ...     decoder=partial(SkipDecoder, width=16), heads=GeometryHeads,
        ...     pnp=partial(PatchPnP, hidden=16, fc_dims=(32, 16), num_groups=4)).eval()
        >>> batch = {"quad": torch.rand(2, 4, 3, 64, 64), "eta": torch.full((2,), 1.5),
        ...          "coords2d": torch.rand(2, 2, 16, 16), "extents": torch.full((2, 3), 0.1),
        ...          "K_roi": torch.tensor([[[80.0, 0, 31.5], [0, 80.0, 31.5], [0, 0, 1]]]).expand(2, 3, 3)}
        >>> out = net(batch)
        >>> out.mask_logits.shape, out.normals.shape, out.nocs.shape, out.R_allo.shape, out.site.shape
        (torch.Size([2, 1, 16, 16]), torch.Size([2, 3, 16, 16]), torch.Size([2, 3, 16, 16]), torch.Size([2, 3, 3]), torch.Size([2, 3]))
    """

    def __init__(
        self,
        in_size: int = 256,
        out_size: int = 64,
        *,
        branches: Mapping[str, Mapping[str, Callable[..., nn.Module]] | None],
        decoder: Callable[..., SkipDecoder],
        heads: Callable[..., GeometryHeads],
        pnp: Callable[..., PatchPnP] | None,
        priors: PolarPriors | None = None,
        image_channels: int = 3,
        coord_channels: int = 2,
        mask_attention: str = "none",
        pnp_grad: float = 1.0,
        encoder_weights: str | Path | None = None,
        channels_last: bool = False,
    ) -> None:
        if mask_attention not in MASK_ATTENTIONS:
            raise ValueError(f"mask_attention must be one of {MASK_ATTENTIONS}, got {mask_attention!r}")
        if not pnp_grad >= 0.0:
            raise ValueError(f"pnp_grad must be >= 0, got {pnp_grad}")
        kept = {name: branch for name, branch in branches.items() if branch is not None}
        if not kept:
            raise ValueError("branches: a PPPNet needs at least one branch (input block + encoder)")
        # pose=True for now: the heads and the PnP head are built below, once their inputs are known
        super().__init__(in_size, out_size, image_channels=image_channels, coord_channels=coord_channels)
        self.mask_attention, self.pnp_grad = mask_attention, float(pnp_grad)
        self.priors = priors
        self.fusions, self.encoders = nn.ModuleDict(), nn.ModuleDict()
        for name, branch in kept.items():
            self.fusions[name], self.encoders[name] = _build_branch(name, branch, priors, image_channels)
        if encoder_weights is not None:
            pretrained = read_encoder_weights(encoder_weights)
            for encoder in self.encoders.values():
                load_pretrained_encoder(encoder, pretrained, source=str(encoder_weights))
        channels = [encoder.channels for encoder in self.encoders.values()]
        self.decoder = _build(decoder, "decoder", encoder_channels=channels, in_size=in_size, out_size=out_size)
        self.heads = _build(heads, "heads", in_channels=self.decoder.width)
        self.predicts_normals = self.heads.normals is not None
        pnp_channels = 3 + 3 * self.predicts_normals + (mask_attention == "concat") + coord_channels
        self.pnp = None if pnp is None else _build(pnp, "pnp", in_channels=pnp_channels, in_size=out_size)
        self.predicts_pose = self.pnp is not None
        self.channels_last = bool(channels_last)
        if self.channels_last:
            # a parameter keeps its layout through load_state_dict (copy_) and its gradients and
            # optimiser states are allocated like it, so converting once here holds for training
            self.to(memory_format=torch.channels_last)

    # -- stages (public so that the benchmark and custom models can time or reuse each one) --

    def compute_priors(
        self, quad: Tensor, eta: Tensor | float, K_roi: Tensor, interfaces: Tensor | int | None = None
    ) -> PolarPriorsResult | None:
        """Physical priors of the quadruplet ROI (None without a priors layer).

        Runs outside any autocast region: the Fresnel inversion needs full precision.

        Args:
            quad: :math:`(B, 4, C, S, S)` linear polarised ROI.
            eta: refractive index, float or :math:`(B,)`.
            K_roi: :math:`(B, 3, 3)` ROI intrinsics (the viewing ray of each pixel).
            interfaces: surfaces the light of each ROI's object crossed (the batch key
                ``interfaces``: 4 for a thin-walled glass vessel, 1 for an opaque body), or None (1).

        Returns:
            :class:`~pppkit.polar.PolarPriorsResult` or None.
        """
        if self.priors is None:
            return None
        with torch.autocast(device_type=quad.device.type, enabled=False):
            rays = view_directions(K_roi, quad.shape[-2], quad.shape[-1])
            return self.priors(quad, eta, rays, interfaces=interfaces)

    def encode(self, quad: Tensor, priors: PolarPriorsResult | None) -> list[list[Tensor]]:
        """Each branch's input block and encoder; one feature pyramid per branch."""
        return [self.encoders[name](fusion(quad, priors)) for name, fusion in self.fusions.items()]

    def maps(self, batch: Mapping[str, Tensor]) -> PoseOutput:
        """Priors, branches, decoder and dense heads: mask logits, NOCS, normals (or None) and the priors."""
        quad = batch["quad"]
        _warn_if_emulated_bf16(quad.device)
        priors = self.compute_priors(quad, batch["eta"], batch["K_roi"], batch.get("interfaces"))
        dense = self.heads(self.decoder(self.encode(quad, priors)))
        return PoseOutput(mask_logits=dense.mask_logits, nocs=dense.nocs, normals=dense.normals, priors=priors)

    def pnp_input(self, maps: PoseOutput, coords2d: Tensor) -> Tensor:
        """Patch-PnP's input ``cat(NOCS, normals, [mask], coords2d)`` (normals only where predicted).

        With ``mask_attention="mul"`` NOCS and normals are multiplied by the mask probability
        ``sigmoid(mask_logits)``; with ``"concat"`` the probability is a channel before ``coords2d``.
        """
        parts = [maps.nocs] + ([maps.normals] if maps.normals is not None else [])
        if self.mask_attention != "none":
            probability = torch.sigmoid(maps.mask_logits)
            parts = [p * probability for p in parts] if self.mask_attention == "mul" else [*parts, probability]
        return torch.cat([*parts, coords2d.to(maps.nocs.dtype)], dim=1)

    def head(self, maps: PoseOutput, batch: Mapping[str, Tensor]) -> PoseOutput:
        """Patch-PnP on ``maps`` (gradient into the maps scaled by ``pnp_grad``): rot6d, R_allo, SITE filled in."""
        if self.pnp is None:
            return maps
        x = self.pnp_input(maps, batch["coords2d"])
        pose = self.pnp(scale_gradient(x, self.pnp_grad), batch["extents"])
        return maps._replace(rot6d=pose.rot6d, R_allo=pose.R_allo, site=pose.site)

    def infer(self, batch: Mapping[str, Tensor], *, bf16: bool | None = None, channels_last: bool = True) -> PoseOutput:
        """Fast inference: input blocks, encoders and decoder under bfloat16 autocast, channels-last.

        The priors, the 1×1 heads and Patch-PnP run in the input's precision (cheap, and the
        rotation's Gram–Schmidt and the SITE regression lose accuracy in bfloat16); outputs are
        in the input's dtype. ``channels_last=True`` converts the module's 4-D weights to the
        channels-last layout in place (values unchanged; :meth:`forward` and training work as
        before). Needs eval mode.

        Args:
            batch: as :meth:`forward`.
            bf16: use bfloat16 autocast for the convolutional trunk; ``None`` (default) uses it
                where the device computes bfloat16 natively (CUDA, or a CPU for which
                :func:`cpu_has_native_bf16` holds): on other CPUs it is emulated and slower.
            channels_last: use the channels-last memory layout.

        Returns:
            :class:`PoseOutput` (inference tensors, no autograd graph).
        """
        if self.training:
            raise RuntimeError("PPPNet.infer needs eval mode: call .eval() first")
        self.check_inputs(batch)
        quad = batch["quad"]
        if channels_last:
            # Outside inference mode: converted parameters must stay ordinary tensors for later training.
            self.to(memory_format=torch.channels_last)
        if bf16 is None:
            bf16 = quad.device.type == "cuda" or (quad.device.type == "cpu" and cpu_has_native_bf16())
        with torch.inference_mode():
            priors = self.compute_priors(quad, batch["eta"], batch["K_roi"], batch.get("interfaces"))
            with torch.autocast(device_type=quad.device.type, dtype=torch.bfloat16, enabled=bf16):
                features = self.decoder(self.encode(quad, priors))
            dense = self.heads(features.to(quad.dtype))
            maps = PoseOutput(mask_logits=dense.mask_logits, nocs=dense.nocs, normals=dense.normals, priors=priors)
            return self.head(maps, batch)


def _build(factory: Callable[..., nn.Module], where: str, **supplied: object) -> nn.Module:
    """``factory(**supplied)``, refusing a partial that presets an argument PPPNet supplies (it would be silently replaced)."""
    clash = sorted(set(supplied) & set(getattr(factory, "keywords", None) or {}))
    if clash:
        shown = ", ".join(f"{where}.{k}" for k in clash)
        raise ValueError(f"{shown}: set by PPPNet from the blocks it connects (remove it from the config)")
    return factory(**supplied)


def _build_branch(
    name: str, branch: Mapping[str, Callable[..., nn.Module]], priors: PolarPriors | None, image_channels: int
) -> tuple[nn.Module, nn.Module]:
    """A branch's ``(input block, encoder)``, refusing pieces that do not fit together (the message names the key)."""
    if not isinstance(branch, Mapping) or set(branch) != {"fusion", "encoder"}:
        got = sorted(branch) if isinstance(branch, Mapping) else type(branch).__name__
        raise ValueError(f"branches.{name} must hold exactly 'fusion' and 'encoder' factories, got {got}")
    for key in ("fusion", "encoder"):
        if not callable(branch[key]) or isinstance(branch[key], nn.Module):
            raise TypeError(
                f"branches.{name}.{key} must be a factory of a module (a class, or _partial_: true in yaml), "
                f"got {type(branch[key]).__name__}"
            )
    fusion = branch["fusion"]()
    if getattr(fusion, "needs_priors", False) and priors is None:
        raise ValueError(f"branches.{name}.fusion ({type(fusion).__name__}) reads the priors, but priors is None")
    if getattr(fusion, "image_channels", image_channels) != image_channels:
        raise ValueError(
            f"branches.{name}.fusion.image_channels is {fusion.image_channels}, the model's image_channels {image_channels}"
        )
    polar = getattr(fusion, "polar_channels", None)
    if polar is not None and priors is not None and polar != (want := image_channels if priors.per_channel else 1):
        raise ValueError(
            f"branches.{name}.fusion.polar_channels must be {want} with priors.per_channel={priors.per_channel}, got {polar}"
        )
    encoder = _build(branch["encoder"], f"branches.{name}.encoder", in_channels=fusion.out_channels)
    if not hasattr(encoder, "channels"):
        raise TypeError(
            f"branches.{name}.encoder ({type(encoder).__name__}) must list its feature channels per level in .channels"
        )
    return fusion, encoder
