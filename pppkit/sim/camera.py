"""The simulator's pinhole camera: intrinsics, resampling, construction from configs, pixel rays."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

__all__ = ["DEFAULT_CAMERA", "Camera", "pixel_rays"]


@dataclass(frozen=True)
class Camera:
    """Pinhole camera (OpenCV convention, pixel centres at integer coordinates).

    Defaults are the paper's polarisation camera: 612x512, fx 351.45, fy 351.48, cx 303.65, cy 251.42.

    Example:
        >>> cam = DEFAULT_CAMERA.scaled(0.25)
        >>> cam.width, cam.height, round(cam.fx, 4)
        (153, 128, 87.8625)
    """

    width: int = 612
    height: int = 512
    fx: float = 351.45
    fy: float = 351.48
    cx: float = 303.65
    cy: float = 251.42

    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, factor: float) -> Camera:
        """The same camera resampled by ``factor`` (image size and intrinsics; pixel centres kept)."""
        return Camera(
            width=max(1, round(self.width * factor)),
            height=max(1, round(self.height * factor)),
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
        )

    @classmethod
    def from_any(cls, camera: Camera | Mapping[str, Any] | None) -> Camera:
        """A camera from ``None`` (the paper's), a :class:`Camera`, or a mapping (e.g. Hydra's).

        A mapping holds any of the fields (the others keep the paper's values) and an optional
        ``scale`` that resamples the result with :meth:`scaled` (applied when it is not 1).

        Args:
            camera: the camera description.

        Returns:
            The :class:`Camera`.

        Raises:
            TypeError: ``camera`` is neither.
            ValueError: the mapping has keys that are not fields nor ``scale``.

        Example:
            >>> Camera.from_any({"scale": 0.5}).width
            306
            >>> Camera.from_any({"width": 640, "height": 480}).height
            480
        """
        if camera is None:
            return DEFAULT_CAMERA
        if isinstance(camera, Camera):
            return camera
        if not isinstance(camera, Mapping):
            raise TypeError(f"camera must be a Camera, a mapping or None, got {type(camera).__name__}")
        cfg = dict(camera)
        scale = float(cfg.pop("scale", 1.0))
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise ValueError(f"camera: unknown keys {unknown}; known: {sorted(known | {'scale'})}")
        base = cls(**cfg) if cfg else DEFAULT_CAMERA
        return base.scaled(scale) if scale != 1.0 else base


DEFAULT_CAMERA = Camera()


@functools.lru_cache(maxsize=8)
def pixel_rays(camera: Camera) -> np.ndarray:
    """Unit camera-frame rays through all pixel centres ``(H, W, 3)`` float64 (cached, read-only)."""
    u = (np.arange(camera.width) - camera.cx) / camera.fx
    v = (np.arange(camera.height) - camera.cy) / camera.fy
    d = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((1, 1))), axis=-1)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    d.setflags(write=False)
    return d
