"""Visibility of the simulator: which surface each pixel sees (ray casting, depth compositing, occluder removal)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .camera import Camera, pixel_rays
from .raycast import Body, RayHits, cast_rays
from .scene import Scene

__all__ = ["Visibility", "cast_into_image", "composite", "nearest_surface"]


@dataclass
class Visibility:
    """What the pixels of a frame see, flat over ``N = H * W`` pixels.

    Attributes:
        scene: the scene, without the clutter that was dropped for hiding too much of the target.
        target: the target's posed :class:`Body`.
        hits: per body (target first, then the kept clutter) its hits and their flat pixel ids.
        plane_range: ``(N,)`` distance along each pixel ray to the background plane (inf: missed).
        depth_range: ``(N,)`` distance along each pixel ray to the nearest surface.
        label: ``(N,)`` int32 nearest surface: 0 background, 1 target, ``2 + i`` clutter ``i``.
        mask: ``(N,)`` bool target pixels, occluded or not; visib: ``(N,)`` bool visible target pixels.
    """

    scene: Scene
    target: Body
    hits: list[tuple[RayHits, np.ndarray]]
    plane_range: np.ndarray
    depth_range: np.ndarray
    label: np.ndarray
    mask: np.ndarray
    visib: np.ndarray


def cast_into_image(body: Body, camera: Camera, rays: np.ndarray) -> tuple[RayHits, np.ndarray]:
    """Cast the pixel rays ``(H, W, 3)`` inside the body's pixel rectangle; return hits and their flat pixel ids ``(n,)``."""
    u0, v0, u1, v1 = body.pixel_rect(camera)
    if u1 <= u0 or v1 <= v0:
        empty = cast_rays(body, np.zeros(3), np.zeros((0, 3)))
        return empty, np.zeros(0, np.int64)
    vv, uu = np.mgrid[v0:v1, u0:u1]
    pix = (vv * camera.width + uu).reshape(-1)
    d = rays.reshape(-1, 3)[pix]
    hits = cast_rays(body, np.zeros(3), d)  # primary rays leave the camera centre
    return hits, pix[hits.ray]


def nearest_surface(plane_range: np.ndarray, hits: list[tuple[RayHits, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Depth compositing: ``(depth_range (N,), label (N,))`` of the nearest of the plane and the bodies."""
    depth_range = plane_range.copy()
    label = np.zeros(len(plane_range), np.int32)  # 0 background, 1 target, 2 + i clutter i
    for i, (body_hits, pix) in enumerate(hits):
        closer = body_hits.dist < depth_range[pix]
        depth_range[pix[closer]] = body_hits.dist[closer]
        label[pix[closer]] = i + 1
    return depth_range, label


def composite(scene: Scene, camera: Camera, min_visib_fract: float) -> Visibility:
    """Cast the pixel rays into the scene and find the nearest surface of each pixel.

    Clutter that occludes the target is dropped (all of it that occludes, deterministically) while
    less than ``min_visib_fract`` of the target stays visible, and the frame is composited again.

    Args:
        scene: the sampled scene.
        camera: the camera.
        min_visib_fract: the least visible fraction of the target that occluders may leave.

    Returns:
        The :class:`Visibility`.
    """
    rays = pixel_rays(camera)
    # background plane everywhere (every pixel ray hits a plane tilted less than 90 deg - half FOV)
    nd = rays.reshape(-1, 3) @ scene.plane_normal
    plane_range = np.where(nd < -1e-9, scene.plane_offset / np.minimum(nd, -1e-9), np.inf)
    obj = scene.obj
    target = Body(obj.mesh, scene.R, scene.t, intersector=obj.intersector, radius=obj.radius)
    bodies = [target] + [b for b, _ in scene.clutter]
    hits = [cast_into_image(body, camera, rays) for body in bodies]
    t_pix = hits[0][1]
    while True:
        depth_range, label = nearest_surface(plane_range, hits)
        occluders = np.unique(label[t_pix])
        occluders = occluders[occluders >= 2] - 2
        if len(occluders) == 0 or (label[t_pix] == 1).mean() >= min_visib_fract:
            break
        # too much occlusion: drop the occluding clutter (deterministic) and composite again
        keep_c = [c for c in range(len(scene.clutter)) if c not in set(occluders.tolist())]
        scene = replace(scene, clutter=[scene.clutter[c] for c in keep_c])
        hits = [hits[0]] + [hits[c + 1] for c in keep_c]
    mask = np.zeros(len(plane_range), bool)
    mask[t_pix] = True
    return Visibility(scene, target, hits, plane_range, depth_range, label, mask, label == 1)
