"""Deployable graphs: torch.export round trip and onnxruntime parity of the whole pipeline, priors included.

Exporting traces the network op by op in Python (tens of seconds for the tiny size on this CPU), so
the whole-network checks are ``slow``; the default run exports the priors alone.
"""

import numpy as np
import pytest
import torch
from torch import nn

from pppkit.apps.compose import compose, compose_model, model_config
from pppkit.models import (
    INPUT_NAMES,
    PoseGraph,
    PoseModel,
    example_inputs,
    export_onnx,
    export_program,
    max_abs_differences,
    onnx_session,
    output_names,
)
from pppkit.polar import PolarPriors, view_directions

#: A graph (onnxruntime or the torch.export program) vs eager PyTorch, float32: every output of the
#: tiny network agrees to this. Dense maps, rot6d and SITE differ by ~1e-7; the largest differences
#: (up to 2.5e-5 seen) are in R, where the Gram-Schmidt of a randomly initialised network's nearly
#: parallel 6D columns amplifies them.
GRAPH_ATOL = 1e-4


def tiny_net() -> PoseModel:
    torch.manual_seed(0)
    net = compose_model("pppnet", ["model/size=tiny"]).eval()
    # non-trivial batch-norm statistics, so that eval-mode folding is exercised
    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.running_mean.uniform_(-0.1, 0.1)
            m.running_var.uniform_(0.5, 1.5)
    return net


class _PerspectivePriors(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.priors = PolarPriors()

    def forward(self, quad, eta, K):
        return tuple(self.priors(quad, eta, view_directions(K, quad.shape[-2], quad.shape[-1])))


def test_priors_export_with_dynamic_batch():
    g = torch.Generator().manual_seed(0)
    K = torch.tensor([[40.0, 0.0, 7.5], [0.0, 41.0, 8.0], [0.0, 0.0, 1.0]])
    args = (torch.rand(2, 4, 3, 16, 16, generator=g), torch.tensor([1.5, 2.75]), K.expand(2, 3, 3).clone())
    batch = torch.export.Dim("batch", min=1, max=64)
    program = torch.export.export(_PerspectivePriors(), args, dynamic_shapes=({0: batch}, {0: batch}, {0: batch}))
    three = (torch.rand(3, 4, 3, 16, 16, generator=g), torch.tensor([1.35, 1.5, 2.75]), K.expand(3, 3, 3).clone())
    for got, want in zip(program.module()(*three), _PerspectivePriors()(*three)):
        torch.testing.assert_close(got, want, atol=1e-6, rtol=1e-5)
    # the eager module keeps its checks
    with pytest.raises(ValueError, match="eta must be > 1"):
        _PerspectivePriors()(three[0], torch.tensor([1.5, 0.9, 1.5]), three[2])


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    net = tiny_net()
    path = export_onnx(net, tmp_path_factory.mktemp("onnx") / "pppnet.onnx")
    return net, path


@pytest.mark.slow
def test_onnxruntime_parity_on_every_output(exported):
    import onnx

    net, path = exported
    model = onnx.load(str(path))
    assert max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx")) >= 18
    session = onnx_session(path, threads=1)
    assert [i.name for i in session.get_inputs()] == list(INPUT_NAMES)
    assert [o.name for o in session.get_outputs()] == list(output_names(net))
    for batch in (1, 5):  # the batch dimension is dynamic (the export traced a batch of 2)
        inputs = example_inputs(net, batch=batch, seed=batch)
        outputs = session.run(None, {k: v.numpy() for k, v in inputs.items()})
        diffs = max_abs_differences(net, outputs, inputs)
        assert set(diffs) == set(output_names(net))
        assert all(d <= GRAPH_ATOL for d in diffs.values()), diffs
        # the pose is a rotation and a translation in front of the camera, not just "close numbers"
        R = torch.as_tensor(outputs[-2])
        torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3).expand(batch, 3, 3), atol=1e-4, rtol=0)


@pytest.mark.slow
def test_torch_export_round_trip(tmp_path):
    net = tiny_net().to(memory_format=torch.channels_last)  # the user's layout is not the graph's concern
    program = export_program(net)
    torch.export.save(program, tmp_path / "pppnet.pt2")
    loaded = torch.export.load(tmp_path / "pppnet.pt2")
    for batch in (1, 3):
        inputs = example_inputs(net, batch=batch, seed=10 + batch)
        outputs = loaded.module()(*(inputs[k] for k in INPUT_NAMES))
        diffs = max_abs_differences(net, outputs, inputs)
        assert all(d <= GRAPH_ATOL for d in diffs.values()), diffs
    assert next(p for p in net.parameters() if p.ndim == 4).is_contiguous(memory_format=torch.channels_last)


SMALL = [
    "model/size=tiny",
    "model_size.decoder_width=16",
    "model_size.in_size=32",
    "model_size.out_size=8",
    "model_size.pnp.hidden=16",
    "model_size.pnp.fc_dims=[16]",
    "model_size.pnp.num_groups=4",
    "model.channels_last=false",
]


def _small_net() -> PoseModel:
    """A PPP-Net small enough to export in a second (ROI 32 -> 8)."""
    return compose_model("pppnet", SMALL)


def test_export_refuses_bad_examples():
    net = _small_net()
    inputs = example_inputs(net, batch=2)
    with pytest.raises(ValueError, match="at least 2 ROIs"):
        export_program(net, example_inputs(net, batch=1))
    with pytest.raises(ValueError, match="missing"):
        export_program(net, {k: v for k, v in inputs.items() if k != "K"})
    with pytest.raises(ValueError, match="eta"):
        export_program(net, {**inputs, "eta": torch.tensor([1.5, 0.5])})
    with pytest.raises(ValueError, match="opset"):
        export_onnx(net, "unused.onnx", inputs, opset=17)
    with pytest.raises(TypeError, match="PoseModel"):
        PoseGraph(nn.Linear(2, 2))
    with pytest.raises(ValueError, match="eval mode"):
        max_abs_differences(net, [], inputs)  # net is in training mode


def test_pose_graph_matches_predictor_path():
    net = _small_net().eval()
    inputs = example_inputs(net, batch=2)
    with torch.no_grad():
        outs = dict(zip(output_names(net), PoseGraph(net)(*(inputs[k] for k in INPUT_NAMES))))
        ref = net(inputs)  # the model reads its keys of the graph's inputs
        R, t = net.decode_pose(ref, inputs["K"], inputs["roi_center"], inputs["roi_size"])
    torch.testing.assert_close(outs["R"], R)
    torch.testing.assert_close(outs["t"], t)
    torch.testing.assert_close(outs["nocs"], ref.nocs)
    assert np.isfinite(outs["t"].numpy()).all()


def test_outputs_follow_what_the_model_predicts():
    pose = ("rot6d", "R_allo", "site", "R", "t")
    with torch.device("meta"):
        rgb = compose_model("rgb", SMALL)
    assert output_names(rgb) == ("mask_logits", "nocs", *pose)
    torch.manual_seed(0)
    maps_only = compose_model("pppnet", [*SMALL, "model.pnp=null"]).eval()
    assert output_names(maps_only) == ("mask_logits", "normals", "nocs")
    inputs = example_inputs(maps_only, batch=2)
    with torch.no_grad():
        outs = PoseGraph(maps_only)(*(inputs[k] for k in INPUT_NAMES))
        ref = maps_only(inputs)
    assert len(outs) == 3
    for got, want in zip(outs, (ref.mask_logits, ref.normals, ref.nocs)):
        torch.testing.assert_close(got, want)


def test_export_command_composes_and_refuses_unknown_formats(tmp_path):
    from pppkit.apps.export import run_export

    cfg = compose("export", ["ckpt=x.ckpt", "formats=[onnx]", "opset=20"])
    assert list(cfg.formats) == ["onnx"] and cfg.opset == 20
    with pytest.raises(ValueError, match="formats"):
        run_export({**cfg, "formats": ["tflite"]}, tmp_path)


@pytest.mark.slow
def test_export_command_writes_a_program_that_matches(tmp_path, capsys):
    import json

    from pppkit.apps.export import run_export

    net = tiny_net()
    ckpt = tmp_path / "tiny.ckpt"
    model_cfg = model_config("pppnet", ["model/size=tiny"])
    torch.save(
        {"state_dict": {f"net.{k}": v for k, v in net.state_dict().items()}, "hyper_parameters": {"model": model_cfg}},
        ckpt,
    )
    cfg = compose("export", [f"ckpt={ckpt}", "formats=[pt2]"])
    summary = run_export(cfg, tmp_path / "out")
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == summary
    assert (tmp_path / "out" / "pppnet.pt2").is_file()
    assert set(summary["max_abs_diff"]["pt2"]) == set(output_names(net))
    assert max(summary["max_abs_diff"]["pt2"].values()) <= GRAPH_ATOL


def test_the_graph_reads_each_rois_interfaces_as_the_model_does():
    """A glass ROI (4 interfaces) gets the transmitted priors in the exported program, as in eager PyTorch."""
    torch.manual_seed(0)
    net = _small_net().eval()
    inputs = example_inputs(net, batch=2)
    glass = {**inputs, "interfaces": torch.tensor([1, 4])}
    program = export_program(net, inputs)
    with torch.no_grad():
        got = dict(zip(output_names(net), program.module()(*(glass[k] for k in INPUT_NAMES))))
        want, opaque = net(glass), net(inputs)
    torch.testing.assert_close(got["nocs"], want.nocs, atol=GRAPH_ATOL, rtol=0)
    torch.testing.assert_close(got["nocs"][0], opaque.nocs[0], atol=GRAPH_ATOL, rtol=0)
    # the second ROI's priors changed, by more than the graph's tolerance (an untrained net: ~7e-4)
    assert (got["nocs"][1] - opaque.nocs[1]).abs().max() > 3 * GRAPH_ATOL
