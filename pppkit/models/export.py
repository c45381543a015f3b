"""Deployable graphs of any pose model, physical priors included: ``torch.export`` programs and ONNX files.

:class:`PoseGraph` is the whole per-ROI pipeline of a :class:`~pppkit.models.PoseModel` as one
module: the raw polarised ROI and its intrinsics in, the model (for PPP-Net: the priors, both
encoders, the decoder, Patch-PnP) and the SITE / allocentric decoding inside, the dense maps and
the egocentric pose out. :func:`export_program` traces it with
``torch.export`` and :func:`export_onnx` writes it with the dynamo ONNX exporter, both with a
dynamic batch dimension. The graphs carry no value checks (a check that reads the data does not
trace): :func:`export_program` and :func:`export_onnx` validate their example inputs eagerly,
and a deployment must feed the same kind of inputs (``eta > 1``, positive ROI sizes).
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from pppkit.geometry import coordinate_map, roi_intrinsics
from pppkit.models.interface import PoseModel

__all__ = [
    "INPUT_NAMES",
    "ONNX_OPSET",
    "PoseGraph",
    "example_inputs",
    "export_onnx",
    "export_program",
    "max_abs_differences",
    "onnx_session",
    "output_names",
]

#: Inputs of :class:`PoseGraph`, in call order.
INPUT_NAMES: tuple[str, ...] = (
    "quad",
    "eta",
    "coords2d",
    "extents",
    "K_roi",
    "K",
    "roi_center",
    "roi_size",
    "interfaces",
)
#: Default ONNX opset (the dynamo exporter's lowest well-supported one).
ONNX_OPSET = 18


def output_names(net: PoseModel) -> tuple[str, ...]:
    """Outputs of :class:`PoseGraph` for ``net``, in order (``normals`` and the pose only where the model predicts them)."""
    maps = ("mask_logits", "normals", "nocs") if net.predicts_normals else ("mask_logits", "nocs")
    return (*maps, *(("rot6d", "R_allo", "site", "R", "t") if net.predicts_pose else ()))


class PoseGraph(nn.Module):
    """A pose model from one batch of ROIs to the egocentric pose, as one traceable module.

    ``forward`` runs the model (:meth:`~pppkit.models.PoseModel.forward`) and
    :meth:`~pppkit.models.PoseModel.decode_pose`, and returns a flat tuple (graph formats have
    no named tuples) in the order of :func:`output_names`.

    Args:
        net: a :class:`~pppkit.models.PoseModel` (put it in eval mode: batch norm then uses its
            running statistics).

    Example:
        >>> from pppkit.apps.compose import compose_model
        >>> net = compose_model("pppnet", ["model/size=tiny", "model_size.in_size=32", "model_size.out_size=8"]).eval()
        >>> graph = PoseGraph(net)
        >>> outs = graph(*example_inputs(net, batch=2).values())
        >>> dict(zip(output_names(net), (tuple(o.shape) for o in outs)))["t"]
        (2, 3)
    """

    def __init__(self, net: PoseModel) -> None:
        super().__init__()
        if not isinstance(net, PoseModel):
            raise TypeError(f"net must be a pppkit.models.PoseModel, got {type(net).__name__}")
        self.net = net

    def forward(
        self,
        quad: Tensor,
        eta: Tensor,
        coords2d: Tensor,
        extents: Tensor,
        K_roi: Tensor,
        K: Tensor,
        roi_center: Tensor,
        roi_size: Tensor,
        interfaces: Tensor,
    ) -> tuple[Tensor, ...]:
        """Dense maps and pose of each ROI.

        Args:
            quad: :math:`(B, 4, C, S, S)` linear polarised ROI (0, 45, 90, 135°), ≥ 0.
            eta: :math:`(B,)` refractive index (> 1).
            coords2d: :math:`(B, 2, s, s)` 2D coordinate map (:func:`~pppkit.geometry.coordinate_map`).
            extents: :math:`(B, 3)` model extents, metres.
            K_roi: :math:`(B, 3, 3)` intrinsics of the ROI (:func:`~pppkit.geometry.roi_intrinsics`).
            K: :math:`(B, 3, 3)` intrinsics of the full image.
            roi_center: :math:`(B, 2)` ROI centre (u, v) in full-image pixels.
            roi_size: :math:`(B,)` ROI side in full-image pixels.
            interfaces: :math:`(B,)` int64 surfaces the light of each ROI's object crossed (the
                object's facts: 1 for an opaque body, 4 for a thin-walled glass vessel); read by
                priors with the transmitted model (``PolarPriors(transmitted=True)``).

        Returns:
            mask_logits :math:`(B, 1, s, s)`, normals :math:`(B, 3, s, s)` (if predicted), nocs
            :math:`(B, 3, s, s)`, rot6d :math:`(B, 6)`, R_allo :math:`(B, 3, 3)`, site :math:`(B, 3)`,
            R :math:`(B, 3, 3)` and t :math:`(B, 3)` (egocentric, metres); the pose only with a learned PnP head.
        """
        out = self.net(
            {
                "quad": quad,
                "eta": eta,
                "coords2d": coords2d,
                "extents": extents,
                "K_roi": K_roi,
                "interfaces": interfaces,
            }
        )
        maps = (out.mask_logits, out.normals, out.nocs) if self.net.predicts_normals else (out.mask_logits, out.nocs)
        if not self.net.predicts_pose:
            return maps
        R, t = self.net.decode_pose(out, K, roi_center, roi_size)
        return (*maps, out.rot6d, out.R_allo, out.site, R, t)


def example_inputs(net: PoseModel, batch: int = 1, seed: int = 0) -> dict[str, Tensor]:
    """Plausible inputs of :class:`PoseGraph` for ``net``: random ROIs of a 612×512 camera.

    Args:
        net: the network (sizes and channels are read from it).
        batch: number of ROIs B.
        seed: seed of the random quadruplet and ROI placement.

    Returns:
        dict of :data:`INPUT_NAMES` → tensors with leading dim B (float32; ``interfaces`` int64, all 1).
    """
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ValueError(f"batch must be a positive int, got {batch!r}")
    g = torch.Generator().manual_seed(seed)
    height, width = 512, 612
    K = torch.tensor([[351.45, 0.0, 303.65], [0.0, 351.48, 251.42], [0.0, 0.0, 1.0]]).expand(batch, 3, 3).contiguous()
    roi_size = 80.0 + 80.0 * torch.rand(batch, generator=g)
    roi_center = torch.tensor([width / 2.0, height / 2.0]) + (torch.rand(batch, 2, generator=g) - 0.5) * 200.0
    S, s = net.in_size, net.out_size
    return {
        "quad": torch.rand(batch, 4, net.image_channels, S, S, generator=g),
        "eta": torch.full((batch,), 1.5),
        "coords2d": coordinate_map(roi_center, roi_size, s, (height, width))[:, : net.coord_channels],
        "extents": torch.full((batch, 3), 0.1),
        "K_roi": roi_intrinsics(K, roi_center, roi_size, S),
        "K": K,
        "roi_center": roi_center,
        "roi_size": roi_size,
        "interfaces": torch.ones(batch, dtype=torch.int64),
    }


def _prepare(net: PoseModel, inputs: Mapping[str, Tensor] | None) -> tuple[PoseGraph, tuple[Tensor, ...]]:
    """The graph module in eval mode and the ordered example inputs, validated by one eager call."""
    if inputs is None:
        inputs = example_inputs(net, batch=2)
    missing = [k for k in INPUT_NAMES if k not in inputs]
    if missing:
        raise ValueError(f"inputs: missing {missing} (need {list(INPUT_NAMES)})")
    args = tuple(inputs[k] for k in INPUT_NAMES)
    if args[0].shape[0] < 2:
        # a batch of 1 specialises the batch dimension to the constant 1 in the traced graph
        raise ValueError(f"inputs: export needs a batch of at least 2 ROIs, got {args[0].shape[0]}")
    # A copy in the contiguous (NCHW) layout: graph formats carry no memory format, and the user's net stays as it is.
    graph = PoseGraph(_contiguous_copy(net)).eval()
    with torch.no_grad():
        graph(*args)  # the eager checks (shapes, eta, K) on the example, which the traced graph will not repeat
    return graph, args


def _contiguous_copy(net: PoseModel) -> PoseModel:
    clone = copy.deepcopy(net)
    clone.to(memory_format=torch.contiguous_format)
    return clone


def _dynamic_shapes() -> dict[str, dict[int, torch.export.Dim]]:
    batch = torch.export.Dim("batch", min=1, max=4096)
    return {name: {0: batch} for name in INPUT_NAMES}


def export_program(net: PoseModel, inputs: Mapping[str, Tensor] | None = None) -> torch.export.ExportedProgram:
    """``torch.export`` program of :class:`PoseGraph` with a dynamic batch dimension.

    Args:
        net: the network (copied; the copy is put in eval mode).
        inputs: example inputs (:data:`INPUT_NAMES` → tensors, batch ≥ 2); default :func:`example_inputs`.

    Returns:
        ``torch.export.ExportedProgram``: ``program.module()(*inputs)`` returns the outputs of
        :func:`output_names`; save with ``torch.export.save(program, "pppnet.pt2")``.
    """
    graph, args = _prepare(net, inputs)
    with torch.no_grad():
        return torch.export.export(graph, args, dynamic_shapes=_dynamic_shapes())


def export_onnx(
    net: PoseModel, path: str | Path, inputs: Mapping[str, Tensor] | None = None, *, opset: int = ONNX_OPSET
) -> Path:
    """Write :class:`PoseGraph` as an ONNX file (dynamo exporter) with a dynamic batch dimension.

    Needs the ``export`` extra (``pip install 'pppkit[export]'``: onnx, onnxscript, onnxruntime).

    Args:
        net: the network (copied; the copy is put in eval mode).
        path: output ``.onnx`` file (weights embedded).
        inputs: example inputs (:data:`INPUT_NAMES` → tensors, batch ≥ 2); default :func:`example_inputs`.
        opset: ONNX opset, ≥ 18.

    Returns:
        ``path``. Inputs and outputs are named as :data:`INPUT_NAMES` and :func:`output_names`.
    """
    if isinstance(opset, bool) or not isinstance(opset, int) or opset < ONNX_OPSET:
        raise ValueError(f"opset must be an int >= {ONNX_OPSET}, got {opset!r}")
    try:
        import onnxscript  # noqa: F401  -- the dynamo exporter needs it; fail here with the remedy
    except ImportError as err:
        raise ImportError("export_onnx needs onnx and onnxscript: pip install 'pppkit[export]'") from err
    graph, args = _prepare(net, inputs)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with torch.no_grad(), warnings.catch_warnings():
        # every input's batch axis is the one shared Dim on purpose: the exporter warns for each repeat
        warnings.filterwarnings("ignore", message="# The axis name: batch will not be used", category=UserWarning)
        torch.onnx.export(
            graph,
            args,
            str(path),
            dynamo=True,
            opset_version=opset,
            input_names=list(INPUT_NAMES),
            output_names=list(output_names(net)),
            dynamic_shapes=_dynamic_shapes(),
            external_data=False,
            verbose=False,
        )
    return path


def onnx_session(path: str | Path, threads: int = 1) -> Any:
    """An onnxruntime CPU ``InferenceSession`` of an exported file with ``threads`` intra-op threads.

    Feed it ``{name: array}`` for :data:`INPUT_NAMES` (float32 numpy arrays):
    ``session.run(None, {k: v.numpy() for k, v in inputs.items()})``.
    """
    try:
        import onnxruntime as ort
    except ImportError as err:
        raise ImportError("onnx_session needs onnxruntime: pip install 'pppkit[export]'") from err
    options = ort.SessionOptions()
    options.intra_op_num_threads = int(threads)
    options.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def max_abs_differences(net: PoseModel, outputs: Sequence[Any], inputs: Mapping[str, Tensor]) -> dict[str, float]:
    """Max abs difference of each graph output against eager PyTorch on the same inputs.

    Args:
        net: the network the graph was exported from, in eval mode.
        outputs: the graph's outputs in the order of :func:`output_names` (tensors or numpy arrays).
        inputs: the inputs they were computed from (:data:`INPUT_NAMES` → tensors).

    Returns:
        output name → max abs difference (NaN where the shapes differ).
    """
    if net.training:
        raise ValueError("net must be in eval mode (the graphs were exported in eval mode): call net.eval()")
    names = output_names(net)
    if len(outputs) != len(names):
        raise ValueError(f"outputs: expected {len(names)} ({list(names)}), got {len(outputs)}")
    with torch.no_grad():
        reference = PoseGraph(net)(*(inputs[k] for k in INPUT_NAMES))
    diffs = {}
    for name, got, want in zip(names, outputs, reference):
        got = torch.as_tensor(got).detach()  # a torch.export module's outputs carry requires_grad
        diffs[name] = float((got - want).abs().max()) if got.shape == want.shape else float("nan")
    return diffs
