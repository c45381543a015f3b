"""PPP-Net and its building blocks: ResNet encoder, input fusion, skip decoder, dense heads.

:class:`PPPNet` composes :class:`~pppkit.polar.PolarPriors` (first layer), :class:`PolarFusion` /
:class:`PriorFusion`, one or two :class:`ResNetEncoder`, :class:`SkipDecoder`,
:class:`GeometryHeads` and :class:`~pppkit.pnp.PatchPnP`; every block is usable on its own.
"""

from pppkit.models.compile import compile_for_training
from pppkit.models.decoder import GeometryHeads, GeometryMaps, SkipDecoder
from pppkit.models.encoder import (
    RESNET_LAYERS,
    BasicBlock,
    ResNetEncoder,
    adapt_input_conv,
    load_pretrained_encoder,
    read_encoder_weights,
)
from pppkit.models.export import (
    INPUT_NAMES,
    ONNX_OPSET,
    PoseGraph,
    example_inputs,
    export_onnx,
    export_program,
    max_abs_differences,
    onnx_session,
    output_names,
)
from pppkit.models.fusion import (
    ConvBNReLU,
    ModalityFusion,
    PolarFusion,
    PriorFusion,
    encode_aolp,
)
from pppkit.models.pppnet import (
    FUSIONS,
    MASK_ATTENTIONS,
    VARIANTS,
    PPPNet,
    PPPNetOutput,
    VariantSpec,
    cpu_has_native_bf16,
    scale_gradient,
)

__all__ = [
    "FUSIONS",
    "INPUT_NAMES",
    "MASK_ATTENTIONS",
    "ONNX_OPSET",
    "RESNET_LAYERS",
    "VARIANTS",
    "BasicBlock",
    "ConvBNReLU",
    "GeometryHeads",
    "GeometryMaps",
    "ModalityFusion",
    "PPPNet",
    "PPPNetOutput",
    "PoseGraph",
    "PolarFusion",
    "PriorFusion",
    "ResNetEncoder",
    "SkipDecoder",
    "VariantSpec",
    "adapt_input_conv",
    "compile_for_training",
    "cpu_has_native_bf16",
    "scale_gradient",
    "encode_aolp",
    "example_inputs",
    "export_onnx",
    "export_program",
    "load_pretrained_encoder",
    "max_abs_differences",
    "onnx_session",
    "output_names",
    "read_encoder_weights",
]
