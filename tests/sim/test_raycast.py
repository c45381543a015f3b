"""MeshIntersector / cast_rays against trimesh's pure-numpy ray-triangle intersector (float64)."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation
from trimesh.ray.ray_triangle import RayMeshIntersector as NumpyIntersector

from pppkit.sim import Body, MeshIntersector, cast_rays, get_object


def _rays_at(mesh, n, rng):
    """Rays from a camera 0.6 m away aimed at random points of the bounding box (hits and misses)."""
    lo, hi = mesh.bounds
    targets = rng.uniform(lo - 0.01, hi + 0.01, size=(n, 3))
    origin = np.array([0.05, -0.03, -0.6])
    d = targets - origin
    return np.broadcast_to(origin, d.shape).copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("name", ["teapot", "fork"])
def test_first_hits_match_float64_reference(name):
    mesh = get_object(name).mesh
    o, d = _rays_at(mesh, 4000, np.random.default_rng(0))
    ray, face, uv, dist = MeshIntersector(mesh).first_hits(o, d)
    ref_tri, ref_ray, ref_loc = NumpyIntersector(mesh).intersects_id(o, d, multiple_hits=False, return_locations=True)
    assert 500 < len(ref_ray) < 3900  # the set has hits and misses
    hit = np.zeros(len(o), bool)
    hit[ray] = True
    ref_hit = np.zeros(len(o), bool)
    ref_hit[ref_ray] = True
    assert (hit != ref_hit).mean() < 0.003  # silhouette-edge rays may differ
    ref_dist = np.full(len(o), np.nan)
    ref_dist[ref_ray] = np.linalg.norm(ref_loc - o[ref_ray], axis=1)
    both = ref_hit[ray]
    err = np.abs(dist[both] - ref_dist[ray[both]])
    assert np.median(err) < 1e-7 and np.quantile(err, 0.995) < 1e-6  # metres
    # barycentrics reproduce the hit point on the hit triangle
    tri = mesh.triangles[face]
    p = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
    gap = np.linalg.norm(p - (o[ray] + dist[:, None] * d[ray]), axis=1)
    assert np.quantile(gap, 0.99) < 1e-6 and gap.max() < 1e-5  # grazing hits: a few micrometres


def test_cast_rays_posed_scaled_body_and_shared_origin():
    mesh = trimesh.creation.box((1.0, 1.0, 1.0))
    R = Rotation.from_euler("xyz", [20, -35, 50], degrees=True).as_matrix()
    body = Body(mesh, R, np.array([0.02, -0.01, 0.8]), scale=np.array([0.1, 0.05, 0.2]))
    rng = np.random.default_rng(1)
    d = rng.normal([0.0, 0.0, 1.0], 0.08, size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    shared = cast_rays(body, np.zeros(3), d)
    full = cast_rays(body, np.zeros((len(d), 3)), d)
    assert np.array_equal(shared.ray, full.ray) and np.array_equal(shared.dist, full.dist)
    # the same box as an explicit mesh in the camera frame, intersected in float64
    posed = mesh.copy()
    posed.apply_scale(body.scale)
    posed.apply_transform(np.block([[R, body.t[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    _, ref_ray, ref_loc = NumpyIntersector(posed).intersects_id(
        np.zeros_like(d), d, multiple_hits=False, return_locations=True
    )
    order = np.argsort(ref_ray)
    assert np.array_equal(shared.ray, ref_ray[order])
    assert np.abs(shared.dist - np.linalg.norm(ref_loc[order], axis=1)).max() < 1e-6
    # normals: unit, outward, the posed mesh's face normals (a box is flat-shaded)
    ref_fn = posed.face_normals[posed.ray.intersects_first(np.zeros_like(d), d)[shared.ray]]
    assert np.abs(shared.face_normals - ref_fn).max() < 1e-9
    assert np.abs(shared.normals - ref_fn).max() < 1e-9


def test_min_dist_leaves_the_surface():
    body = Body(trimesh.creation.box((0.1, 0.1, 0.1)), np.eye(3), np.zeros(3))
    start = np.array([[0.0, 0.0, -0.05]])  # on the front face, looking in
    inward = np.array([[0.0, 0.0, 1.0]])
    hits = cast_rays(body, start, inward, min_dist=1e-5)
    assert hits.ray.tolist() == [0]
    assert abs(hits.dist[0] - 0.1) < 1e-6  # the back face, not the face it starts on
    assert hits.face_normals[0].round(6).tolist() == [0.0, 0.0, 1.0]


def test_errors_name_the_problem():
    body = Body(trimesh.creation.box((0.1, 0.1, 0.1)), np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="directions must be"):
        cast_rays(body, np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="directions must be"):
        cast_rays(body, np.zeros(2), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="triangles"):
        MeshIntersector(trimesh.Trimesh(vertices=np.zeros((3, 3)), faces=np.zeros((0, 3), int)))
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="normals must be"):
        MeshIntersector(box, normals=np.zeros((3, 3, 3)))
    empty = cast_rays(body, np.zeros(3), np.zeros((0, 3)))
    assert empty.ray.shape == (0,) and empty.face_normals.shape == (0, 3)
