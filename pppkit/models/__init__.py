"""PPP-Net and its building blocks: ResNet encoder, input fusion, skip decoder, dense heads.

:class:`PPPNet` composes :class:`~pppkit.polar.PolarPriors` (first layer), :class:`PolarFusion` /
:class:`PriorFusion`, one or two :class:`ResNetEncoder`, :class:`SkipDecoder`,
:class:`GeometryHeads` and :class:`~pppkit.pnp.PatchPnP`; every block is usable on its own.
"""

from pppkit.models.decoder import GeometryHeads, GeometryMaps, SkipDecoder
from pppkit.models.encoder import (
    RESNET_LAYERS,
    BasicBlock,
    ResNetEncoder,
    adapt_input_conv,
)
from pppkit.models.fusion import (
    ConvBNReLU,
    ModalityFusion,
    PolarFusion,
    PriorFusion,
    encode_aolp,
)
from pppkit.models.pppnet import FUSIONS, MASK_ATTENTIONS, VARIANTS, PPPNet, PPPNetOutput, VariantSpec, cpu_has_native_bf16

__all__ = [
    "FUSIONS",
    "MASK_ATTENTIONS",
    "RESNET_LAYERS",
    "VARIANTS",
    "BasicBlock",
    "ConvBNReLU",
    "GeometryHeads",
    "GeometryMaps",
    "ModalityFusion",
    "PPPNet",
    "PPPNetOutput",
    "PolarFusion",
    "PriorFusion",
    "ResNetEncoder",
    "SkipDecoder",
    "VariantSpec",
    "adapt_input_conv",
    "cpu_has_native_bf16",
    "encode_aolp",
]
