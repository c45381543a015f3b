"""Embree ray casting of posed meshes: hits, distances, barycentrics, surface attributes.

Embree (embreex) finds the first triangle along each ray and returns its barycentric coordinates
and hit distance in float32 (relative error ~1e-7: below a micrometre at these scales, a few
micrometres at grazing incidence; tests/sim/test_raycast.py compares with a float64 reference);
hit points, normals and NOCS are interpolated from them in float64. Rays are cast in the model frame of each body, so a mesh's Embree scene is built once
(:class:`MeshIntersector`) and reused across poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh

from .camera import Camera
from .mesh import corner_normals

__all__ = ["Body", "MeshIntersector", "RayHits", "cast_rays"]


class MeshIntersector:
    """Embree scene of a triangle mesh in its model frame, with the per-face data of its hits.

    Built once per mesh (building the BVH costs milliseconds) and reused for every pose; not
    picklable (worker processes build their own).

    Args:
        mesh: triangle mesh (model frame).
        normals: ``(F, 3, 3)`` per-corner shading normals (crease-aware ones computed when ``None``).
    """

    def __init__(self, mesh: trimesh.Trimesh, normals: np.ndarray | None = None) -> None:
        from embreex import mesh_construction, rtcore_scene

        faces = np.asarray(mesh.faces, dtype=np.int64)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError(f"mesh must have (F, 3) triangles with F > 0, got {faces.shape}")
        self._scene = rtcore_scene.EmbreeScene()
        mesh_construction.TriangleMesh(
            scene=self._scene,
            vertices=np.asarray(mesh.vertices, dtype=np.float32),
            indices=faces.astype(np.int32),
        )
        tri = np.asarray(mesh.vertices, dtype=np.float64)[faces]
        self.corners = tri  # (F, 3, 3) vertices of each face
        self.normals = corner_normals(mesh) if normals is None else np.asarray(normals, np.float64)
        if self.normals.shape != tri.shape:
            raise ValueError(f"normals must be {tri.shape}, got {self.normals.shape}")
        self.face_normals = np.asarray(mesh.face_normals, dtype=np.float64)

    def first_hits(
        self, origins: np.ndarray, directions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """First triangle along each model-frame ray.

        Args:
            origins: ``(N, 3)`` ray origins.
            directions: ``(N, 3)`` ray directions (any length: distances are in its units).

        Returns:
            ``(ray, face, uv, dist)``: indices ``(n,)`` of the rays that hit, their faces ``(n,)``,
            barycentrics ``(n, 2)`` of corners 1 and 2, and distances ``(n,)`` along the ray.
        """
        if len(origins) == 0:
            return (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0))
        out = self._scene.run(
            np.ascontiguousarray(origins, dtype=np.float32),
            np.ascontiguousarray(directions, dtype=np.float32),
            output=1,
        )
        ray = np.nonzero(out["primID"] >= 0)[0]
        face = out["primID"][ray].astype(np.int64)
        uv = np.stack([out["u"][ray], out["v"][ray]], axis=1).astype(np.float64)
        return ray, face, uv, out["tfar"][ray].astype(np.float64)


@dataclass(eq=False)
class Body:
    """A mesh placed in the camera frame: ``x_cam = R (scale * x_mesh) + t``.

    Args:
        mesh: triangle mesh (model frame).
        R: ``(3, 3)`` rotation; t: ``(3,)`` translation (metres).
        scale: ``(3,)`` per-axis scale applied in the model frame (1 for real objects).
        intersector: :class:`MeshIntersector` of ``mesh`` (built when ``None``; pass a cached one
            to reuse its Embree scene across poses).
        radius: bounding-sphere radius of the unscaled mesh about its origin (computed when ``None``).
    """

    mesh: trimesh.Trimesh
    R: np.ndarray
    t: np.ndarray
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    intersector: MeshIntersector | None = None
    radius: float | None = None

    def __post_init__(self) -> None:
        if self.intersector is None:
            self.intersector = MeshIntersector(self.mesh)
        self.R = np.asarray(self.R, dtype=np.float64)
        self.t = np.asarray(self.t, dtype=np.float64).reshape(3)
        self.scale = np.asarray(self.scale, dtype=np.float64).reshape(3)
        if self.radius is None:
            self.radius = float(np.linalg.norm(self.mesh.vertices, axis=1).max())
        self.radius = float(self.radius) * float(self.scale.max())

    def pixel_rect(self, camera: Camera) -> tuple[int, int, int, int]:
        """Conservative pixel rectangle ``(u0, v0, u1, v1)`` (exclusive end) covering the body."""
        x, y, z = self.t
        r = self.radius * 1.05 + 1e-4
        if z - r <= 1e-3:
            return 0, 0, camera.width, camera.height
        us = [camera.cx + camera.fx * (x + sx * r) / (z + sz * r) for sx in (-1, 1) for sz in (-1, 1)]
        vs = [camera.cy + camera.fy * (y + sy * r) / (z + sz * r) for sy in (-1, 1) for sz in (-1, 1)]
        u0, u1 = max(0, math.floor(min(us))), min(camera.width, math.ceil(max(us)) + 1)
        v0, v1 = max(0, math.floor(min(vs))), min(camera.height, math.ceil(max(vs)) + 1)
        return u0, v0, max(u0, u1), max(v0, v1)


@dataclass
class RayHits:
    """First hits of a set of rays on a body.

    Attributes:
        ray: ``(n,)`` indices of the rays that hit.
        face: ``(n,)`` triangle indices.
        bary: ``(n, 3)`` barycentric coordinates of the hit on its triangle.
        dist: ``(n,)`` distance along the (unit, camera-frame) ray, metres.
        points_model: ``(n, 3)`` hit points in the (unscaled) model frame.
        normals: ``(n, 3)`` unit shading normals in the camera frame (outward).
        body: the body that was hit.
    """

    ray: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    dist: np.ndarray
    points_model: np.ndarray
    normals: np.ndarray
    body: Body = field(repr=False)

    @property
    def face_normals(self) -> np.ndarray:
        """``(n, 3)`` unit geometric normals in the camera frame (outward), computed on access."""
        return _to_camera_normals(self.body, self.body.intersector.face_normals[self.face])


def _to_camera_normals(body: Body, n_model: np.ndarray) -> np.ndarray:
    n = (n_model / body.scale) @ body.R.T  # normals transform with the inverse transpose
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


def cast_rays(body: Body, origins: np.ndarray, directions: np.ndarray, min_dist: float = 0.0) -> RayHits:
    """First intersections of camera-frame rays with a body.

    Args:
        body: the posed mesh.
        origins: ``(N, 3)`` ray origins (camera frame, metres), or one ``(3,)`` origin for all rays.
        directions: ``(N, 3)`` unit ray directions (camera frame).
        min_dist: hits closer than this along the ray are ignored (to leave a surface).

    Returns:
        :class:`RayHits` for the rays that hit (``dist > min_dist``).

    Example:
        >>> box = Body(trimesh.creation.box((0.1, 0.1, 0.1)), np.eye(3), np.array([0.0, 0.0, 1.0]))
        >>> hits = cast_rays(box, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))
        >>> round(float(hits.dist[0]), 6), hits.normals[0].round(6).tolist()
        (0.95, [0.0, 0.0, -1.0])
    """
    origins = np.asarray(origins, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    if directions.ndim != 2 or directions.shape[1] != 3 or origins.shape not in ((3,), directions.shape):
        raise ValueError(
            f"directions must be (N, 3) and origins (N, 3) or (3,), got {directions.shape} and {origins.shape}"
        )
    # model frame; the direction keeps the camera-frame length, so Embree's distance is metres
    o_m = ((origins - body.t) @ body.R) / body.scale
    d_m = (directions @ body.R) / body.scale
    if o_m.ndim == 1:
        o_m = np.broadcast_to(o_m, d_m.shape)
    isect = body.intersector
    ray, face, uv, dist = isect.first_hits(o_m + d_m * min_dist if min_dist > 0 else o_m, d_m)
    dist = dist + min_dist
    bary = np.concatenate([1.0 - uv.sum(axis=1, keepdims=True), uv], axis=1)
    points = np.einsum("ni,nij->nj", bary, isect.corners[face])
    n_shading = np.einsum("ni,nij->nj", bary, isect.normals[face])
    return RayHits(
        ray,
        face,
        bary,
        dist,
        points,
        _to_camera_normals(body, n_shading),
        body,
    )
