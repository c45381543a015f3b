"""Shared fixtures for pppkit.sim tests: a small camera, a sphere mesh, angle helpers."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pppkit.sim import DEFAULT_CAMERA

SMALL = DEFAULT_CAMERA.scaled(0.35)  # 214 x 179


@pytest.fixture(scope="session")
def small_camera():
    return SMALL


@pytest.fixture(scope="session")
def sphere_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "sphere.stl"
    trimesh.creation.icosphere(4, radius=40.0).export(path)  # mm
    return path


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between (3, ...) unit vector fields, degrees."""
    return np.degrees(np.arccos(np.clip((a * b).sum(0), -1.0, 1.0)))


def flip_azimuth(n: np.ndarray) -> np.ndarray:
    """The normal with azimuth + pi (the AOLP ambiguity)."""
    return np.stack([-n[0], -n[1], n[2]])
