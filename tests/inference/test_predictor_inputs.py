"""The Predictor's batch goes through PPPNet's input checks (predict_rois no longer skips them)."""

from __future__ import annotations

import pytest
import torch

from pppkit.inference.predictor import Predictor
from pppkit.inference.rois import predict_rois
from pppkit.models import PPPNet

MODEL = {"encoder_depth": 18, "decoder_width": 32, "in_size": 32, "out_size": 8,
         "patch_pnp": {"hidden": 32, "fc_dims": [64, 32], "num_groups": 8}}  # fmt: skip


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    torch.manual_seed(0)
    net = PPPNet(**MODEL)
    ckpt = {"hyper_parameters": {"model": MODEL, "objects": [{"obj_id": 1, "eta": 1.5, "extents": [0.1, 0.1, 0.1]}]},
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
    [("coords2d", torch.zeros(1, 2, 4, 4), "coords2d"), ("extents", torch.zeros(1, 2), "extents")],
)
def test_bad_batch_raises_naming_the_input(predictor, key, value, name):
    batch = {**_batch(predictor), key: value}
    with pytest.raises(ValueError, match=name):
        predict_rois(predictor.net.eval(), batch, ("patch",))
