"""RoiConfig: one ROI geometry for the datasets, the DataModule, the Predictor and the yaml defaults."""

from __future__ import annotations

import inspect
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import pppkit
from pppkit.data import PolarPoseDataset, SimulatedPolarDataset, make_sample
from pppkit.data.datamodule import PolarDataModule
from pppkit.geometry import RoiConfig, clip_window, roi_window
from pppkit.inference.predictor import Predictor

CONF = Path(pppkit.__file__).parent / "conf" / "data"


def _defaults(fn) -> dict:
    params = inspect.signature(fn).parameters
    return {f.name: params[f.name].default for f in fields(RoiConfig) if f.name in params}


@pytest.mark.parametrize("fn", [PolarPoseDataset, SimulatedPolarDataset])
def test_signature_defaults_are_the_config_defaults(fn):
    want = asdict(RoiConfig())
    got = {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in _defaults(fn).items()}
    assert got == {k: want[k] for k in got} and len(got) == len(want)


def test_the_datamodule_and_the_predictor_take_one_roi_node():
    assert PolarDataModule(None, ["can"]).roi == RoiConfig()
    assert PolarDataModule(None, ["can"], roi={"in_size": 32, "out_size": 8, "padding": 1.25}).roi == RoiConfig(
        32, 8, 1.25
    )
    assert inspect.signature(Predictor).parameters["roi"].default is None  # None: the checkpoint's ROI
    with pytest.raises(ValueError, match=r"roi: unknown keys \['pad'\]"):
        RoiConfig.from_any({"pad": 1.2})


@pytest.mark.parametrize("name", ["layout.yaml", "online.yaml", "simulated.yaml"])
def test_yaml_defaults_are_the_config_defaults(name):
    roi = yaml.safe_load((CONF / name).read_text()).get("roi")
    if name == "online.yaml":  # it inherits simulated.yaml's node
        assert roi is None
        return
    want = asdict(RoiConfig())
    assert set(roi) == set(want), name  # one node holds every field
    for key in ("padding", "zoom_scale", "zoom_shift", "bbox_jitter", "targets"):
        got = tuple(roi[key]) if isinstance(roi[key], list) else roi[key]
        assert got == want[key], (name, key)


def test_square_and_window_match_make_sample():
    roi = RoiConfig(in_size=32, out_size=8, bbox_jitter=0.1)
    box = torch.tensor([40.0, 30.0, 20.0, 12.0])
    gen = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    center, size = roi.square(box[None], generator=gen())
    sample = make_sample(
        torch.rand(4, 3, 96, 128), torch.ones(96, 128, dtype=torch.bool), torch.zeros(3, 96, 128),
        torch.zeros(3, 96, 128), torch.eye(3), torch.tensor([0.0, 0.0, 0.5]),
        torch.tensor([[100.0, 0, 64], [0, 100.0, 48], [0, 0, 1]]), box, _meta(),
        roi=roi, generator=gen(),
    )  # fmt: skip
    assert torch.equal(sample["roi_center"], center[0]) and torch.equal(sample["roi_size"], size[0])
    assert roi.window(box.numpy()) == roi_window(box.numpy(), RoiConfig(bbox_jitter=0.1))


def test_bad_sizes_name_the_arguments():
    with pytest.raises(ValueError, match="in_size and out_size must be >= 1"):
        RoiConfig(in_size=0)


def _meta():
    from pppkit.data import ObjectMeta
    from pppkit.sim import get_object

    return ObjectMeta.from_object(get_object("can", num_points=10))


def _stripe_frame():
    """A 96 x 128 frame whose object is a two-pixel-wide stripe (columns 36, 37; rows 30 .. 49)."""
    H, W = 96, 128
    mask = torch.zeros(H, W, dtype=torch.bool)
    mask[30:50, 36:38] = True
    nocs = torch.zeros(3, H, W)
    nocs[:, 30:50, 36], nocs[:, 30:50, 37] = 0.2, 0.8
    normals = torch.zeros(3, H, W)
    normals[2, 30:50, 36] = -1.0
    normals[0, 30:50, 37], normals[2, 30:50, 37] = 0.6, -0.8
    K = torch.tensor([[100.0, 0, 64], [0, 100.0, 48], [0, 0, 1]])
    return torch.rand(4, 3, H, W, generator=torch.Generator().manual_seed(0)), mask, normals, nocs, K


def _stripe_sample(roi, window=None):
    quad, mask, normals, nocs, K = _stripe_frame()
    origin = (0, 0)
    if window is not None:
        x0, y0, x1, y1 = window
        quad, mask, normals, nocs = (
            quad[..., y0:y1, x0:x1],
            mask[y0:y1, x0:x1],
            normals[:, y0:y1, x0:x1],
            nocs[:, y0:y1, x0:x1],
        )
        origin = (x0, y0)
    box = torch.tensor([40.0, 30.0, 20.0, 20.0])  # ROI centre (50, 40), side 30: 10 cells of 3 x 3 pixels
    return make_sample(
        quad, mask, normals, nocs, torch.eye(3), torch.tensor([0.0, 0.0, 0.5]), K, box, _meta(),
        roi=roi, origin=origin, image_size=(96, 128),
    )  # fmt: skip


def test_make_sample_coverage_targets_of_a_thin_stripe_by_hand():
    roi = RoiConfig(in_size=20, out_size=10)
    s = _stripe_sample(roi)
    # ROI x in [35, 65]: cell column 0 = [35, 38] holds the stripe's [35.5, 37.5], 2/3 of its width;
    # ROI y in [25, 55]: cell row 1 = [28, 31] holds [29.5, 31] (1/2), rows 2..7 all, row 8 = [49, 52] 1/6
    rows = torch.tensor([0, 0.5, 1, 1, 1, 1, 1, 1, 1 / 6, 0])
    want = torch.zeros(10, 10)
    want[:, 0] = rows * 2 / 3
    assert torch.allclose(s["mask"][0], want, atol=1e-6)
    covered = s["mask"][0] > 0
    # NOCS: the two columns weighted by their equal areas; normals: unit mean of the two
    assert torch.allclose(s["nocs"][:, covered], torch.full((3, int(covered.sum())), 0.5), atol=1e-6)
    n = torch.nn.functional.normalize(torch.tensor([0.6, 0.0, -1.8]), dim=0)
    assert torch.allclose(s["normals"][:, covered], n[:, None].expand(3, int(covered.sum())), atol=1e-6)
    assert (s["nocs"][:, ~covered] == 0).all() and (s["normals"][:, ~covered] == 0).all()
    # the same sample from a window of the frame (what the on-disk dataset reads)
    w = _stripe_sample(roi, clip_window(roi.window(np.array([40.0, 30.0, 20.0, 20.0])), 96, 128))
    for key in ("mask", "nocs", "normals"):
        assert torch.allclose(w[key], s[key], atol=1e-5), key


def test_make_sample_nearest_targets_are_the_old_binary_crop():
    s = _stripe_sample(RoiConfig(in_size=20, out_size=10, targets="nearest"))
    assert set(torch.unique(s["mask"]).tolist()) <= {0.0, 1.0}
    # cell centres x = 36.5 + 3 k: the nearest-pixel mask cannot hold a fraction of the stripe
    assert float(s["mask"][0, :, 0].sum()) in (0.0, 7.0, 8.0)
    with pytest.raises(ValueError, match="targets must be one of"):
        RoiConfig(targets="area")
