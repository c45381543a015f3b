"""RoiConfig: one ROI geometry for the datasets, the DataModule, the Predictor and the yaml defaults."""

from __future__ import annotations

import inspect
from dataclasses import asdict, fields
from pathlib import Path

import pytest
import torch
import yaml

import pppkit
from pppkit.data import PolarPoseDataset, SimulatedPolarDataset, make_sample
from pppkit.data.datamodule import PolarDataModule
from pppkit.geometry import RoiConfig, roi_window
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
    for key in ("padding", "zoom_scale", "zoom_shift", "bbox_jitter"):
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
