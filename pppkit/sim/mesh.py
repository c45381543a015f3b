"""Mesh utilities of the object zoo: shading normals, surface sampling and procedural shape parts."""

from __future__ import annotations

import itertools
import math

import numpy as np
import trimesh

__all__ = ["arc_tube", "bend", "corner_normals", "densify", "extrude_convex", "revolve", "sample_surface"]


def corner_normals(mesh: trimesh.Trimesh, crease_angle: float = math.radians(30.0)) -> np.ndarray:
    """Per-corner vertex normals that stay smooth across gentle edges and sharp across creases.

    Each corner's normal is the area-weighted mean of the normals of the faces sharing its vertex
    whose normal is within ``crease_angle`` of the corner's own face normal.

    Args:
        mesh: triangle mesh with ``F`` faces.
        crease_angle: edges with a dihedral angle above this stay sharp (radians).

    Returns:
        ``(F, 3, 3)`` unit normals, ``[f, c]`` for corner ``c`` of face ``f``.

    Example:
        >>> n = corner_normals(trimesh.creation.box((1.0, 1.0, 1.0)))
        >>> bool(np.allclose(np.abs(n).max(-1), 1.0))  # box corners stay sharp
        True
    """
    faces = mesh.faces
    fn = mesh.face_normals
    area = mesh.area_faces
    num_f = len(faces)
    corner_vertex = faces.reshape(-1)  # corner i = 3 f + c
    corner_face = np.repeat(np.arange(num_f), 3)
    # faces incident to each vertex, as CSR (vertex -> faces)
    order = np.argsort(corner_vertex, kind="stable")
    sorted_v = corner_vertex[order]
    starts = np.searchsorted(sorted_v, np.arange(len(mesh.vertices)))
    ends = np.searchsorted(sorted_v, np.arange(len(mesh.vertices)), side="right")
    degree = (ends - starts)[corner_vertex]
    pair_corner = np.repeat(np.arange(3 * num_f), degree)
    offsets = np.arange(len(pair_corner)) - np.repeat(np.cumsum(degree) - degree, degree)
    pair_face = corner_face[order[starts[corner_vertex[pair_corner]] + offsets]]
    keep = np.einsum("ij,ij->i", fn[corner_face[pair_corner]], fn[pair_face]) >= math.cos(crease_angle)
    acc = np.zeros((3 * num_f, 3))
    np.add.at(acc, pair_corner[keep], fn[pair_face[keep]] * area[pair_face[keep], None])
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    acc = np.where(norm > 0, acc / np.maximum(norm, 1e-30), fn[corner_face])
    return acc.reshape(num_f, 3, 3)


def sample_surface(mesh: trimesh.Trimesh, num: int, seed: int) -> np.ndarray:
    """Area-uniform surface points ``(num, 3)`` float32 of a mesh, deterministic for a seed."""
    rng = np.random.default_rng(seed)
    area = mesh.area_faces
    face = rng.choice(len(area), size=num, p=area / area.sum())
    r1, r2 = rng.random(num), rng.random(num)
    s = np.sqrt(r1)
    tri = mesh.triangles[face]
    return (tri[:, 0] * (1 - s)[:, None] + tri[:, 1] * (s * (1 - r2))[:, None] + tri[:, 2] * (s * r2)[:, None]).astype(
        np.float32
    )


def revolve(profile: list[tuple[float, float]], sections: int = 72) -> trimesh.Trimesh:
    """Surface of revolution about +z of a (radius, height) profile from axis to axis."""
    mesh = trimesh.creation.revolve(np.asarray(profile, dtype=np.float64), sections=sections)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def densify(profile: list[tuple[float, float]], step: float) -> list[tuple[float, float]]:
    """Insert points so that profile segments are at most ``step`` long (smooth shading)."""
    out = [profile[0]]
    for a, b in itertools.pairwise(profile):
        n = max(1, math.ceil(math.dist(a, b) / step))
        out.extend((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n) for k in range(1, n + 1))
    return out


def arc_tube(major: float, minor: float, start: float, stop: float, sections: int = 40) -> trimesh.Trimesh:
    """Part of a torus in the xz-plane (a handle), angles from +x toward +z."""
    torus = trimesh.creation.torus(major, minor, major_sections=sections * 2, minor_sections=24)
    torus.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    centers = torus.triangles_center
    ang = np.arctan2(centers[:, 2], centers[:, 0])
    keep = (ang >= start) & (ang <= stop)
    part = torus.submesh([np.nonzero(keep)[0]], append=True)
    return part


def extrude_convex(outline: np.ndarray, thickness: float) -> trimesh.Trimesh:
    """Prism of a convex counter-clockwise polygon (x, y), centred in z."""
    n = len(outline)
    fan = np.stack([np.zeros(n - 2, int), np.arange(1, n - 1), np.arange(2, n)], axis=1)
    prism = trimesh.creation.extrude_triangulation(outline, fan, thickness)
    prism.apply_translation([0, 0, -thickness / 2])
    if prism.volume < 0:
        prism.invert()
    return prism


def bend(mesh: trimesh.Trimesh, start: float, curvature: float) -> trimesh.Trimesh:
    """Bend along +x beyond ``start`` (cutlery is not flat), after subdividing for smoothness."""
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=0.004)
    v = v.copy()
    d = np.clip(v[:, 0] - start, 0.0, None)
    v[:, 2] += curvature * d**2
    return trimesh.Trimesh(v, f, process=True)
