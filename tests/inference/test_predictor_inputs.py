"""The Predictor's batch goes through the pose model's input checks (predict_rois no longer skips them)."""

from __future__ import annotations

import pytest
import torch

from pppkit.apps.compose import model_config
from pppkit.config import instantiate_config
from pppkit.inference.predictor import Predictor
from pppkit.inference.rois import predict_rois


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    torch.manual_seed(0)
    model = model_config("pppnet", ["model/size=tiny", "model_size.in_size=32", "model_size.out_size=8"])
    net = instantiate_config(model)
    ckpt = {"hyper_parameters": {"model": model, "objects": [{"obj_id": 1, "eta": 1.5, "extents": [0.1, 0.1, 0.1]}]},
            "state_dict": {f"net.{k}": v for k, v in net.state_dict().items()}}  # fmt: skip
    return Predictor(ckpt, methods=("patch",))


def _batch(predictor: Predictor) -> dict[str, torch.Tensor]:
    K = torch.tensor([[100.0, 0.0, 40.0], [0.0, 100.0, 30.0], [0.0, 0.0, 1.0]])
    return predictor.make_batch(torch.rand(4, 3, 60, 80), K, [[30.0, 20.0, 16.0, 12.0]], [1])


def test_good_batch_predicts(predictor):
    pred = predict_rois(predictor.net.eval(), _batch(predictor), ("patch",))
    assert pred.poses["patch"].R.shape == (1, 3, 3)


@pytest.mark.parametrize(
    "key, value, name",
    [
        ("coords2d", torch.zeros(1, 2, 4, 4), "coords2d"),
        ("extents", torch.zeros(1, 2), "extents"),
        ("K_roi", torch.eye(3), "K_roi"),
    ],
)
def test_bad_batch_raises_naming_the_input(predictor, key, value, name):
    batch = {**_batch(predictor), key: value}
    with pytest.raises(ValueError, match=name):
        predict_rois(predictor.net.eval(), batch, ("patch",))
