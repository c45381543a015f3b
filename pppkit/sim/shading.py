"""Shading of the simulator: Fresnel reflectance and the diffuse, specular and transmitted radiance of surfaces.

Radiance is unpolarised (S0); :mod:`pppkit.sim.polarisation` gives it its polarisation. Surfaces
are lit by the scene's environment (order-2 spherical harmonics for the diffuse part, a blurred
map lookup for glossy lobes) and reflect the background plane where a secondary ray hits it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from .camera import Camera, pixel_rays
from .compositing import Visibility
from .environment import ProceduralTexture
from .materials import Material
from .raycast import Body, RayHits, cast_rays
from .scene import Scene

__all__ = ["ShadedImage", "SurfacePoints", "fresnel_reflectance", "fresnel_rs_rp", "shade_image", "shade_surface"]


@dataclass(frozen=True)
class SurfacePoints:
    """The visible points of one surface, ``n`` of them, in the frames the shaders need.

    Attributes:
        pix: ``(n,)`` flat ids of the pixels that see them.
        normals: ``(n, 3)`` camera-frame unit normals (facing the camera once the caller has flipped
            back faces).
        d: ``(n, 3)`` unit viewing rays.
        points: ``(n, 3)`` camera-frame points.
        points_model: ``(n, 3)`` model-frame points (scaled by the body's scale for the textures).
    """

    pix: np.ndarray
    normals: np.ndarray
    d: np.ndarray
    points: np.ndarray
    points_model: np.ndarray


def fresnel_rs_rp(cos_i: np.ndarray, ior: complex) -> tuple[np.ndarray, np.ndarray]:
    """Fresnel power reflectances ``(R_s, R_p)`` at incidence ``cos_i`` into relative index ``ior``.

    Complex ``ior`` describes a conductor; ``ior < 1`` leaving a denser medium (total internal
    reflection gives 1).

    Example:
        >>> rs, rp = fresnel_rs_rp(np.array(np.cos(np.arctan(1.5))), 1.5)  # Brewster's angle
        >>> round(float(rp), 12)
        0.0
    """
    c = np.clip(np.asarray(cos_i, dtype=np.float64), 0.0, 1.0).astype(np.complex128)
    n = complex(ior)
    ct = np.sqrt(1.0 - (1.0 - c * c) / (n * n))
    tiny = 1e-300  # grazing incidence at the critical angle: 0 / 0, the limit is total reflection
    rs = (c - n * ct + tiny) / (c + n * ct + tiny)
    rp = (n * c - ct + tiny) / (n * c + ct + tiny)
    return np.clip(np.abs(rs) ** 2, 0.0, 1.0), np.clip(np.abs(rp) ** 2, 0.0, 1.0)


def fresnel_reflectance(cos_i: np.ndarray, ior: complex) -> np.ndarray:
    """Unpolarised Fresnel reflectance ``(R_s + R_p) / 2`` (see :func:`fresnel_rs_rp`).

    Example:
        >>> round(float(fresnel_reflectance(np.array(1.0), 1.5)), 4)
        0.04
        >>> round(float(fresnel_reflectance(np.array(0.1), 1 / 1.5)), 12)  # total internal reflection
        1.0
    """
    rs, rp = fresnel_rs_rp(cos_i, ior)
    return 0.5 * (rs + rp)


def _refract(d: np.ndarray, n: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Refract unit ``d`` at unit ``n`` (facing against ``d``) with ``ratio = n1 / n2``; returns (dir, tir)."""
    c = -np.einsum("ij,ij->i", d, n)
    k = 1.0 - ratio * ratio * (1.0 - c * c)
    tir = k < 0
    out = ratio * d + (ratio * c - np.sqrt(np.maximum(k, 0.0)))[:, None] * n
    out[tir] = (d + 2 * c[:, None] * n)[tir]
    return out / np.linalg.norm(out, axis=1, keepdims=True), tir


def _reflect(d: np.ndarray, n: np.ndarray) -> np.ndarray:
    return d - 2.0 * np.einsum("ij,ij->i", d, n)[:, None] * n


def _plane_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.cross(normal, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(normal, a)


def _plane_uv(scene: Scene, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """In-plane coordinates ``(..., 2)`` of points on the background plane, and its irradiance / pi."""
    a, b = _plane_frame(scene.plane_normal)
    uv = points.astype(np.float32) @ np.stack([a, b], axis=1).astype(np.float32)
    irr = scene.env.irradiance(scene.plane_normal[None])[0] / math.pi
    return uv, irr.astype(np.float32)


def _illumination(scene: Scene, pattern: np.ndarray) -> np.ndarray:
    """Slowly varying illumination over the plane, in [0.5, 1.5], from its light pattern (in place)."""
    lt = scene.plane_light
    pattern *= lt.color_b[0] - lt.color_a[0]
    pattern += lt.color_a[0] + 0.5
    return pattern


def _plane_radiance(scene: Scene, points: np.ndarray) -> np.ndarray:
    """Diffuse radiance ``(N, 3)`` of the background plane at points on it ``(N, 3)``."""
    uv, irr = _plane_uv(scene, points)
    light = _illumination(scene, scene.plane_light.pattern(uv))
    return scene.plane_texture(uv) * light[:, None] * irr


def _plane_radiance_image(scene: Scene, points: np.ndarray) -> np.ndarray:
    """Diffuse radiance channel-first ``(3, H, W)`` of the background plane at ``points (H, W, 3)``."""
    uv, irr = _plane_uv(scene, points)
    h, w = uv.shape[:2]
    # the illumination varies slowly: evaluate it at 1/4 resolution
    quarter = scene.plane_light.pattern(np.ascontiguousarray(uv[::4, ::4]))
    light = _illumination(scene, cv2.resize(quarter, (w, h), interpolation=cv2.INTER_LINEAR))
    out = scene.plane_texture.image(uv)
    out *= light
    out *= irr[:, None, None]
    return out


def _trace_far(scene: Scene, origins: np.ndarray, dirs: np.ndarray, roughness: float) -> np.ndarray:
    """Radiance arriving along secondary rays: the background plane if hit, else the environment."""
    out = scene.env.lookup(dirs, roughness)
    nd = dirs @ scene.plane_normal
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (scene.plane_offset - origins @ scene.plane_normal) / nd
    hit = (nd < -1e-6) & (s > 0)
    if hit.any():
        out[hit] = _plane_radiance(scene, origins[hit] + s[hit, None] * dirs[hit])
    return out


def _view_cos(surface: SurfacePoints) -> np.ndarray:
    """``cos`` of the viewing angle ``(n,)``."""
    return np.clip(-np.einsum("ij,ij->i", surface.d, surface.normals), 0.0, 1.0)


def _albedo(material: Material, texture: ProceduralTexture | None, surface: SurfacePoints) -> np.ndarray:
    """The albedo / tint ``(n or 1, 3)``: the texture's, else the material's."""
    if texture is None:
        return np.asarray(material.albedo, np.float32)[None]
    return texture(surface.points_model)


def _mirror_radiance(scene: Scene, surface: SurfacePoints, roughness: float) -> np.ndarray:
    """Radiance ``(n, 3)`` arriving along the mirror directions of the viewing rays."""
    return _trace_far(scene, surface.points, _reflect(surface.d, surface.normals), roughness)


def _shade_dielectric(
    scene: Scene, material: Material, texture: ProceduralTexture | None, surface: SurfacePoints
) -> tuple[np.ndarray, np.ndarray]:
    """Diffuse + specular radiance (S0) of a plastic/ceramic surface."""
    F = fresnel_reflectance(_view_cos(surface), material.render_ior.real)[:, None].astype(np.float32)
    diffuse = (1.0 - F) * _albedo(material, texture, surface) * scene.env.irradiance(surface.normals) / math.pi
    specular = material.specular * F * _mirror_radiance(scene, surface, material.roughness)
    return diffuse.astype(np.float32), specular.astype(np.float32)


def _shade_metal(
    scene: Scene, material: Material, texture: ProceduralTexture | None, surface: SurfacePoints
) -> np.ndarray:
    """Specular radiance (S0) of a conductor: its tint times the complex-index Fresnel reflectance."""
    R = fresnel_reflectance(_view_cos(surface), material.render_ior)[:, None].astype(np.float32)
    tint = _albedo(material, texture, surface)
    return (tint * R * _mirror_radiance(scene, surface, material.roughness)).astype(np.float32)


def _shade_transparent(
    scene: Scene, body: Body, material: Material, surface: SurfacePoints, max_interfaces: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Transmitted background (traced through every interface), front reflection, transmitted DOLP.

    The s and p transmittances are multiplied over the interfaces (as if their planes of incidence
    were aligned), giving the DOLP ``(T_p - T_s) / (T_p + T_s)`` of the transmitted light, with the
    diffuse-like AOLP of the front surface.
    """
    eta = material.render_ior.real
    d = surface.d
    rs0, rp0 = fresnel_rs_rp(_view_cos(surface), eta)
    F = (0.5 * (rs0 + rp0))[:, None].astype(np.float32)
    specular = material.specular * F * _mirror_radiance(scene, surface, material.roughness)
    t_s, t_p = 1.0 - rs0, 1.0 - rp0
    absorb = np.ones((len(d), 3))
    ray_d, _ = _refract(d, surface.normals, 1.0 / eta)
    ray_o = surface.points.copy()
    inside = np.ones(len(d), bool)
    transmit_per_cm = np.asarray(material.albedo, np.float64)
    active = np.arange(len(d))
    for _ in range(max_interfaces):
        if len(active) == 0:
            break
        hits = cast_rays(body, ray_o[active], ray_d[active], min_dist=1e-5)
        # rays that miss have left the object for good and keep their direction
        idx = active[hits.ray]
        path = hits.dist
        was_inside = inside[idx]
        absorb[idx[was_inside]] *= transmit_per_cm[None] ** (path[was_inside][:, None] / 0.01)
        rd = ray_d[idx]
        n = hits.normals.copy()
        going_out = np.einsum("ij,ij->i", rd, hits.face_normals) > 0
        n[going_out] *= -1.0  # face the incoming ray
        c = np.clip(-np.einsum("ij,ij->i", rd, n), 0.0, 1.0)
        new_d = np.empty_like(rd)
        tir = np.zeros(len(idx), bool)
        rs, rp = np.empty(len(idx)), np.empty(len(idx))
        # ratio = n1 / n2 of the refraction; the Fresnel relative index is n2 / n1
        for ratio, sel in ((eta, going_out), (1.0 / eta, ~going_out)):
            if sel.any():
                new_d[sel], tir[sel] = _refract(rd[sel], n[sel], ratio)
                rs[sel], rp[sel] = fresnel_rs_rp(c[sel], 1.0 / ratio)
        ok = idx[~tir]
        t_s[ok] *= 1.0 - rs[~tir]
        t_p[ok] *= 1.0 - rp[~tir]
        ray_o[idx] = ray_o[idx] + path[:, None] * rd
        ray_d[idx] = new_d
        inside[idx] = np.where(tir, going_out, ~going_out)
        active = idx
    weight = (0.5 * (t_s + t_p))[:, None] * absorb
    transmitted = weight.astype(np.float32) * _trace_far(scene, ray_o, ray_d, 0.0)
    dolp_t = np.clip((t_p - t_s) / np.maximum(t_p + t_s, 1e-12), 0.0, 1.0).astype(np.float32)
    return transmitted.astype(np.float32), specular.astype(np.float32), dolp_t


def shade_surface(
    scene: Scene,
    body: Body,
    material: Material,
    texture: ProceduralTexture | None,
    surface: SurfacePoints,
    max_interfaces: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Diffuse and specular radiance ``(N, 3)`` of visible surface points by material kind.

    Args:
        scene: the scene (environment, background plane).
        body: the posed body hit (traced through for transparent materials).
        material: its material; texture: its texture (or None).
        surface: the visible points (:class:`SurfacePoints`; normals facing the camera).
        max_interfaces: refraction events traced through transparent bodies.

    Returns:
        ``(diffuse, specular, transmitted_dolp)``: the transmitted light of a transparent body
        counts as its diffuse part with its DOLP ``(N,)`` (None for the other kinds); conductors
        have no diffuse part.
    """
    if material.kind == "diffuse":
        diffuse, specular = _shade_dielectric(scene, material, texture, surface)
        return diffuse, specular, None
    if material.kind == "metal":
        specular = _shade_metal(scene, material, texture, surface)
        return np.zeros_like(specular), specular, None
    return _shade_transparent(scene, body, material, surface, max_interfaces)


@functools.lru_cache(maxsize=8)
def _rays_f32(camera: Camera) -> np.ndarray:
    """``(H, W, 3)`` float32 pixel rays (cached, read-only)."""
    rays = pixel_rays(camera).astype(np.float32)
    rays.setflags(write=False)
    return rays


@dataclass
class ShadedImage:
    """Unpolarised radiance and normals of every pixel, channel-first over ``N = H * W`` pixels.

    Attributes:
        normals: ``(3, N)`` float32 camera-frame normals of the surface each pixel sees.
        diffuse, specular: ``(3, N)`` float32 radiance (S0) of the diffuse and specular parts.
        pix: ``(n,)`` flat ids of the visible target pixels.
        target_normals: ``(n, 3)`` their normals (facing the camera); target_points: ``(n, 3)``
            their model-frame points.
        transmitted_dolp: ``(n,)`` DOLP of the light a transparent target transmits (else None).
    """

    normals: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    pix: np.ndarray
    target_normals: np.ndarray
    target_points: np.ndarray
    transmitted_dolp: np.ndarray | None


def _visible(hits: RayHits, pix: np.ndarray, sel: np.ndarray, flat_rays: np.ndarray) -> SurfacePoints:
    """The hits ``sel`` that are nearest, as :class:`SurfacePoints`."""
    idx, pix = np.nonzero(sel)[0], pix[sel]
    d = flat_rays[pix]
    return SurfacePoints(pix, hits.normals[idx], d, d * hits.dist[idx, None], hits.points_model[idx])


def shade_image(vis: Visibility, camera: Camera, max_interfaces: int) -> ShadedImage:
    """Shade the nearest surface of every pixel: the background plane, the target and the clutter.

    Maps are channel-first ``(3, N)``: the forward model runs ~25 % faster on contiguous channels.

    Args:
        vis: the frame's :class:`~pppkit.sim.compositing.Visibility`.
        camera: the camera.
        max_interfaces: refraction events traced through a transparent target.

    Returns:
        The :class:`ShadedImage`.
    """
    scene, H, W = vis.scene, camera.height, camera.width
    flat_rays = pixel_rays(camera).reshape(-1, 3)
    # the background plane everywhere first; surfaces in front overwrite their pixels
    normals_map = np.empty((3, H * W), np.float32)
    normals_map[:] = scene.plane_normal[:, None]
    plane_pts = _rays_f32(camera) * np.minimum(vis.plane_range, 1e3).astype(np.float32).reshape(H, W, 1)
    diffuse = _plane_radiance_image(scene, plane_pts).reshape(3, H * W)
    specular = np.zeros((3, H * W), np.float32)

    t_hits, t_pix = vis.hits[0]
    target = _visible(t_hits, t_pix, vis.visib[t_pix], flat_rays)
    n_t = target.normals
    backfacing = np.einsum("ij,ij->i", n_t, target.d) > 0
    n_t[backfacing] *= -1.0  # open meshes seen from inside: the visible side faces the camera
    normals_map[:, target.pix] = n_t.T
    mat = scene.obj.material
    d, s, transmitted_dolp = shade_surface(scene, vis.target, mat, scene.object_texture, target, max_interfaces)
    diffuse[:, target.pix], specular[:, target.pix] = d.T, s.T

    for i, (body, surf) in enumerate(scene.clutter):
        hits, cpix = vis.hits[i + 1]
        clutter = _visible(hits, cpix, vis.label[cpix] == i + 2, flat_rays)
        clutter = replace(clutter, points_model=clutter.points_model * body.scale)
        normals_map[:, clutter.pix] = clutter.normals.T
        d, s, _ = shade_surface(scene, body, surf.material, surf.texture, clutter, max_interfaces)
        diffuse[:, clutter.pix], specular[:, clutter.pix] = d.T, s.T
    return ShadedImage(normals_map, diffuse, specular, target.pix, n_t, target.points_model, transmitted_dolp)
