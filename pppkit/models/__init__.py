"""Pose models: the interface every consumer relies on, PPP-Net and its building blocks.

:class:`PoseModel` / :class:`PoseOutput` are the pose-model interface that training, evaluation,
export and the Predictor read. :class:`PPPNet` composes :class:`~pppkit.polar.PolarPriors`
(first layer), one branch per encoder (an input block — :class:`PolarFusion`,
:class:`PriorFusion`, :class:`MeanImage`, :class:`ConcatInputs` — and a :class:`ResNetEncoder`),
a :class:`SkipDecoder`, :class:`GeometryHeads` and :class:`~pppkit.pnp.PatchPnP`; every block is
usable on its own, and ``conf/model/*.yaml`` compose them with Hydra.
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
    ConcatInputs,
    ConvBNReLU,
    MeanImage,
    ModalityFusion,
    PolarFusion,
    PriorFusion,
    encode_aolp,
)
from pppkit.models.interface import POSE_INPUT_KEYS, PoseModel, PoseOutput
from pppkit.models.pppnet import MASK_ATTENTIONS, PPPNet, cpu_has_native_bf16, scale_gradient

__all__ = [
    "INPUT_NAMES",
    "MASK_ATTENTIONS",
    "ONNX_OPSET",
    "RESNET_LAYERS",
    "POSE_INPUT_KEYS",
    "BasicBlock",
    "ConcatInputs",
    "ConvBNReLU",
    "GeometryHeads",
    "GeometryMaps",
    "MeanImage",
    "ModalityFusion",
    "PPPNet",
    "PoseModel",
    "PoseOutput",
    "PoseGraph",
    "PolarFusion",
    "PriorFusion",
    "ResNetEncoder",
    "SkipDecoder",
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
