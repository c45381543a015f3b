"""Camera.from_any: one way from None, a Camera or a mapping (with ``scale``) to a camera, used everywhere."""

from __future__ import annotations

import numpy as np
import pytest

from pppkit.data import SimulatedPolarDataset, write_dataset
from pppkit.sim import DEFAULT_CAMERA, Camera


def test_from_any_forms():
    assert Camera.from_any(None) is DEFAULT_CAMERA
    cam = Camera(100, 80, 90.0, 91.0, 49.5, 39.5)
    assert Camera.from_any(cam) is cam
    assert Camera.from_any({"scale": 0.25}) == DEFAULT_CAMERA.scaled(0.25)
    assert Camera.from_any({"width": 100, "height": 80, "scale": 0.5}) == Camera(100, 80).scaled(0.5)
    assert Camera.from_any({"width": 100, "height": 80}) == Camera(100, 80)


def test_from_any_errors_name_the_argument():
    with pytest.raises(ValueError, match="camera: unknown keys \\['focal'\\]"):
        Camera.from_any({"focal": 3.0})
    with pytest.raises(TypeError, match="camera must be"):
        Camera.from_any(0.5)


def test_datasets_and_writer_accept_a_scale_mapping(tmp_path):
    # both used Camera(**mapping), where `scale` raised TypeError
    ds = SimulatedPolarDataset(["can"], length=1, camera={"scale": 0.1}, in_size=16, out_size=4)
    assert ds.camera == DEFAULT_CAMERA.scaled(0.1)
    write_dataset(tmp_path, ["can"], num_frames=1, camera={"scale": 0.1}, progress=False)
    from pppkit.io import load_scene_camera

    K = next(iter(load_scene_camera(tmp_path / "can" / "scene_camera.json").values()))["K"]
    np.testing.assert_allclose(np.asarray(K).reshape(3, 3), DEFAULT_CAMERA.scaled(0.1).K)
