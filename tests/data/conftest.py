"""Shared fixtures for pppkit.data tests: a small camera and a small written dataset."""

from __future__ import annotations

import pytest

from pppkit.data import DEFAULT_CAMERA, write_dataset


@pytest.fixture(scope="session")
def small_camera():
    return DEFAULT_CAMERA.scaled(0.35)  # 214 x 179


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("dataset")
    write_dataset(
        root,
        ["cup", "can"],
        num_frames=5,
        seed=3,
        camera=DEFAULT_CAMERA.scaled(0.3),
        train_fraction=0.4,
        progress=False,
    )
    return root
