"""Box overlays project like OpenCV; report tables put the solvers side by side."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from pppkit.reporting.pictures import box_corners, draw_box_overlay, project_box
from pppkit.reporting.report import recall_table


def test_project_box_matches_opencv():
    g = torch.Generator().manual_seed(0)
    rvec = torch.randn(3, generator=g, dtype=torch.float64) * 0.7
    R = torch.from_numpy(cv2.Rodrigues(rvec.numpy())[0])
    t = torch.tensor([0.02, -0.01, 0.6], dtype=torch.float64)
    K = torch.tensor([[351.45, 0, 303.65], [0, 351.48, 251.42], [0, 0, 1]], dtype=torch.float64)
    extents = torch.tensor([0.08, 0.12, 0.05], dtype=torch.float64)
    ours = project_box(R[None], t[None], extents[None], K[None])[0]
    ref, _ = cv2.projectPoints(box_corners(extents[None])[0].numpy(), rvec.numpy(), t.numpy(), K.numpy(), None)
    np.testing.assert_allclose(ours.numpy(), ref[:, 0], atol=1e-9)


def test_points_behind_the_camera_are_not_drawn():
    K = torch.tensor([[100.0, 0, 32], [0, 100.0, 32], [0, 0, 1]])
    uv = project_box(torch.eye(3)[None], torch.tensor([[0.0, 0.0, -1.0]]), torch.full((1, 3), 0.1), K[None])
    assert torch.isnan(uv).all()
    image = np.zeros((64, 64, 3), np.uint8)
    nan = torch.full((3, 3), float("nan"))
    out = draw_box_overlay(
        image,
        K,
        torch.full((3,), 0.1),
        torch.eye(3),
        torch.tensor([0.0, 0.0, 0.5]),
        nan,
        torch.full((3,), float("nan")),
    )
    assert (out[..., 1] > 0).any() and not (out[..., 2] > 0).any()  # GT (green) drawn, failed prediction (blue) not


def test_recall_table_side_by_side():
    m = {
        "methods": {
            "patch": {
                "objects": {"can": {"add_s@0.02d": 0.1, "add_s@0.05d": 0.2, "add_s@0.1d": 0.3}},
                "mean": {"add_s@0.02d": 0.1, "add_s@0.05d": 0.2, "add_s@0.1d": 0.3},
            },
            "ransac": {
                "objects": {"can": {"add_s@0.02d": 0.0, "add_s@0.05d": 0.5, "add_s@0.1d": None}},
                "mean": {"add_s@0.02d": 0.0, "add_s@0.05d": 0.5, "add_s@0.1d": None},
            },
        }
    }
    lines = recall_table(m, ["patch", "ransac"]).splitlines()
    assert lines[0].startswith("| object | Patch-PnP 0.02d | Patch-PnP 0.05d | Patch-PnP 0.1d | RANSAC-PnP 0.02d")
    assert lines[2] == "| can | 10.0 | 20.0 | 30.0 | 0.0 | 50.0 | – |"


def _overlay_with_prediction(t_pred, size=160):
    K = torch.tensor([[200.0, 0, size / 2], [0, 200.0, size / 2], [0, 0, 1]])
    image = np.zeros((size, size, 3), np.uint8)
    extents = torch.full((3,), 0.1)
    return draw_box_overlay(image, K, extents, torch.eye(3), torch.tensor([0.0, 0.0, 0.5]), torch.eye(3), t_pred)


def _blue(out):
    return (out[..., 2] > 200) & (out[..., 1] < 150)


def test_a_prediction_that_straddles_the_camera_is_drawn_clipped_and_said_so():
    inside = _overlay_with_prediction(torch.tensor([0.0, 0.0, 0.5]))
    near = _overlay_with_prediction(torch.tensor([0.02, 0.0, 0.01]))  # half the box behind the camera
    assert _blue(inside).any() and _blue(near).sum() > 50
    # the note sits in the bottom rows, where the centred boxes do not reach
    assert not _blue(inside)[-20:, :60].any() and _blue(near)[-20:, :60].any()


def test_a_prediction_outside_the_image_is_said_to_be_outside():
    out = _overlay_with_prediction(torch.tensor([5.0, 0.0, 0.5]))  # far to the side
    blue = _blue(out)
    assert blue.any() and blue[:-20].sum() == 0  # only the note is blue
