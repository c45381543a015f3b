"""Bad input to the inference layer gets a clear error naming it: boxes outside the image, corrupt checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lit_support import compose

from pppkit.config import instantiate_config, plain
from pppkit.inference.checkpoint import CheckpointError, load_checkpoint
from pppkit.inference.predictor import Predictor
from pppkit.training.module import PPPLitModule

K = np.array([[40.0, 0.0, 31.5], [0.0, 40.0, 23.5], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """An untrained tiny PPP-Net saved as pppkit-train saves it (plain hyperparameters + state dict)."""
    cfg = compose("train", ["model/size=tiny"])
    objects = [
        {"obj_id": 1, "name": "box", "eta": 1.5, "extents": [0.1, 0.07, 0.05], "diameter": 0.13, "symmetric": False}
    ]
    module = PPPLitModule(model=instantiate_config(cfg.model), model_config=plain(cfg.model), objects=objects)
    path = tmp_path_factory.mktemp("ckpt") / "model.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams), "global_step": 0}, path)
    return path


@pytest.mark.parametrize(
    ("box", "message"),
    [
        ([64.0, 10.0, 8.0, 8.0], "outside the 64x48 image"),  # right of the image
        ([-20.0, 10.0, 20.0, 8.0], "outside the 64x48 image"),  # ends exactly at the left border
        ([10.0, 48.0, 8.0, 8.0], "outside the 64x48 image"),  # below
        ([10.0, 10.0, 0.0, 8.0], "no width or height"),
        ([10.0, float("nan"), 8.0, 8.0], "non-finite"),
    ],
)
def test_a_box_that_is_not_on_the_image_is_named(checkpoint, box, message):
    predictor = Predictor(checkpoint, methods=("patch",))
    quad = torch.rand(4, 3, 48, 64)
    with pytest.raises(ValueError, match=r"boxes\[1\] = .*" + message):
        predictor(quad, K, [[20.0, 10.0, 16.0, 16.0], box], [1, 1])
    assert predictor(quad, K, [[-4.0, -4.0, 8.0, 8.0]], [1]).poses["patch"].R.shape == (1, 3, 3)  # partly inside: fine


def test_a_corrupt_checkpoint_is_named_and_unsafe_loading_is_not_advised(checkpoint, tmp_path):
    data = checkpoint.read_bytes()
    cases = {
        "truncated.ckpt": data[: len(data) // 2],
        "random.ckpt": np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes(),
        "empty.ckpt": b"",
        "text.ckpt": b"hello",
    }
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(CheckpointError) as err:
            load_checkpoint(tmp_path / name)
        text = str(err.value)
        assert str(tmp_path / name) in text and "corrupt" in text, text
        assert "weights_only=False" not in text and "weights_only` set to `False" not in text
        assert err.value.__cause__ is None and err.value.__suppress_context__  # torch's advice is not chained


def test_a_checkpoint_holding_python_objects_is_refused_safely(tmp_path):
    path = tmp_path / "objects.ckpt"
    torch.save({"state_dict": {}, "hyper_parameters": {"model": {}}, "extra": np.random.default_rng(0)}, path)
    with pytest.raises(
        CheckpointError, match=r"objects\.ckpt: cannot read this checkpoint: it holds Python objects"
    ) as err:
        load_checkpoint(path)
    assert "weights_only=False" not in str(err.value) and "never runs code" in str(err.value)


def test_a_torch_file_that_is_not_a_pppkit_checkpoint_is_named(tmp_path):
    path = tmp_path / "weights.pt"
    torch.save({"weight": torch.zeros(2)}, path)
    with pytest.raises(CheckpointError, match=r"weights\.pt: not a pppkit checkpoint"):
        load_checkpoint(path)
