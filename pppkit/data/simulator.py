"""Polarimetric ray-cast simulator: one posed object in a lit, textured, cluttered scene.

Per frame: scene depth, full and visible masks, camera-frame normals, NOCS, GT pose, boxes,
visible fraction, and the polarisation quadruplet made by :func:`pppkit.polar.polarisation_stokes`
from per-pixel diffuse and specular radiance with each material's DOLP, then exposure, shot and
read noise and quantisation. See ``docs/simulator.md`` for what is modelled and what approximated.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import cv2
import numpy as np
import torch
import trimesh
from scipy.spatial.transform import Rotation

from pppkit.polar import (
    dolp_diffuse,
    dolp_specular,
    dolp_specular_complex,
    intensities_from_stokes,
    polarisation_stokes,
    view_directions,
)

from .environment import (
    Environment,
    ProceduralTexture,
    sample_environment,
    sample_texture,
)
from .materials import Material
from .raycast import (
    DEFAULT_CAMERA,
    Body,
    Camera,
    MeshIntersector,
    RayHits,
    cast_rays,
    pixel_rays,
)
from .zoo import ObjectModel, get_object

__all__ = [
    "RENDERER_VERSION",
    "Frame",
    "Scene",
    "SceneConfig",
    "fresnel_reflectance",
    "fresnel_rs_rp",
    "render_frame",
    "render_scene",
    "sample_scene",
    "upright_rotation",
]


#: Version of what the renderer draws, stored in every dataset fingerprint: raise it with any change
#: that alters rendered bytes, so datasets rendered before the change are not silently reused.
RENDERER_VERSION = 1


@dataclass(frozen=True)
class SceneConfig:
    """Scene sampling and sensor parameters of the simulator.

    Args:
        distance: range of the object's depth ``t_z`` (metres).
        center_margin: the projected object centre stays this fraction of the image away from the borders.
        background_gap: range of the gap between the object's bounding sphere and the background plane (m).
        background_tilt: maximum tilt of the background plane from fronto-parallel (radians).
        num_clutter: inclusive range of the number of clutter objects.
        occluder_prob: probability that a clutter object is placed on the line of sight of the target.
        env_size: ``(He, We)`` of the environment map.
        exposure: range of the exposure (fraction of full scale reached by the 99th percentile).
        full_well: sensor full-well capacity (electrons at full scale), sets the shot noise.
        read_noise: read noise in electrons.
        bits: 8 or 16 (quantisation), or 0 for no quantisation (float output).
        noise: whether to add shot and read noise.
        mosaic: ``None`` or a pattern for :func:`pppkit.polar.mosaic` (``"rgb"``), adds ``Frame.raw``.
        max_interfaces: refraction events traced through transparent objects.
        min_visib_fract: occluding clutter is removed when less of the target than this stays visible.
        rotation: ``"uniform"`` (any rotation, uniform on SO(3)) or ``"upright"`` (tabletop views:
            the model's +z axis is the table's up, turned by a uniform yaw about it, seen from an
            ``elevation`` above the table plane, with a camera roll up to ``roll``).
        elevation: range of the camera's elevation above the table plane (radians; ``"upright"``).
        roll: largest camera roll about the optical axis (radians; ``"upright"``).
    """

    distance: tuple[float, float] = (0.25, 0.5)
    center_margin: float = 0.25
    background_gap: tuple[float, float] = (0.05, 0.4)
    background_tilt: float = math.radians(30.0)
    num_clutter: tuple[int, int] = (0, 2)
    occluder_prob: float = 0.3
    env_size: tuple[int, int] = (64, 128)
    exposure: tuple[float, float] = (0.55, 0.9)
    full_well: float = 10000.0
    read_noise: float = 2.5
    bits: int = 8
    noise: bool = True
    mosaic: str | None = None
    max_interfaces: int = 6
    min_visib_fract: float = 0.3
    rotation: str = "uniform"
    elevation: tuple[float, float] = (math.radians(15.0), math.radians(75.0))
    roll: float = math.radians(15.0)

    @classmethod
    def from_any(cls, config: SceneConfig | Mapping[str, Any] | None) -> SceneConfig:
        """A config from ``None`` (defaults), a :class:`SceneConfig` or a mapping (e.g. Hydra's).

        Example:
            >>> SceneConfig.from_any({"distance": [0.3, 0.4], "bits": 16}).distance
            (0.3, 0.4)
        """
        if config is None:
            return cls()
        if isinstance(config, cls):
            return config
        if not isinstance(config, Mapping):
            raise TypeError(
                f"config must be a SceneConfig, a mapping or None, got {type(config).__name__}"
            )
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(config) - known)
        if unknown:
            raise ValueError(
                f"unknown SceneConfig keys {unknown}; known: {sorted(known)}"
            )
        # sequences (lists, Hydra ListConfig) -> tuples so the config stays hashable and frozen
        cfg = {
            k: v if isinstance(v, (str, int, float, bool)) or v is None else tuple(v)
            for k, v in config.items()
        }
        return cls(**cfg)

    def __post_init__(self) -> None:
        if self.bits not in (0, 8, 16):
            raise ValueError(f"bits must be 0, 8 or 16, got {self.bits}")
        if not 0 < self.distance[0] <= self.distance[1]:
            raise ValueError(
                f"distance must be an increasing positive range, got {self.distance}"
            )
        if self.rotation not in ("uniform", "upright"):
            raise ValueError(f"rotation must be 'uniform' or 'upright', got {self.rotation!r}")
        if not -math.pi / 2 <= self.elevation[0] <= self.elevation[1] <= math.pi / 2:
            raise ValueError(f"elevation must be an increasing range in [-pi/2, pi/2], got {self.elevation}")


@dataclass
class _Surface:
    """Shading description of a clutter or background surface."""

    material: Material
    texture: ProceduralTexture | None


@dataclass
class Scene:
    """A sampled scene: target pose, clutter bodies, background plane, environment."""

    obj: ObjectModel
    R: np.ndarray
    t: np.ndarray
    clutter: list[tuple[Body, _Surface]]
    plane_normal: np.ndarray  # unit, facing the camera (n_z < 0)
    plane_offset: float  # plane: n . x = offset (< 0)
    plane_texture: ProceduralTexture
    plane_light: ProceduralTexture
    env: Environment
    object_texture: ProceduralTexture | None
    exposure: float


@dataclass
class Frame:
    """One rendered frame (arrays channel-first, camera frame, metres).

    Attributes:
        quad: ``(4, 3, H, W)`` float32 polarised images (0/45/90/135 deg), linear, in [0, 1]
            (quantised to ``bits`` when ``bits > 0``: values are ``q / (2**bits - 1)``).
        depth: ``(H, W)`` float32 scene depth ``z`` (metres) of the nearest surface (background included).
        mask: ``(H, W)`` bool, full (unoccluded) target mask; mask_visib: visible part.
        normals: ``(3, H, W)`` float32 unit camera-frame normals of the target (0 outside ``mask_visib``).
        nocs: ``(3, H, W)`` float32 NOCS of the target in [0, 1] (0 outside ``mask_visib``).
        R, t: GT pose model->camera (``(3, 3)``, ``(3,)`` metres); K: ``(3, 3)``.
        obj_id, eta: object id and the priors' refractive index.
        bbox_obj, bbox_visib: ``(4,)`` int xywh boxes of the full and visible mask (-1s when empty).
        px_count_all, px_count_visib, visib_fract: BOP ``scene_gt_info`` statistics.
        bits: quantisation of ``quad``; raw: ``(H, W)`` mosaic when requested.
        components: per-pixel noise-free parts when ``return_components``: ``diffuse``, ``specular``
            (3, H, W) radiance, ``diffuse_dolp``, ``specular_dolp`` (H, W), ``stokes`` (3, 3, H, W), ``gain``.
    """

    quad: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    mask_visib: np.ndarray
    normals: np.ndarray
    nocs: np.ndarray
    R: np.ndarray
    t: np.ndarray
    K: np.ndarray
    obj_id: int
    eta: float
    bbox_obj: np.ndarray
    bbox_visib: np.ndarray
    px_count_all: int
    px_count_visib: int
    visib_fract: float
    bits: int
    raw: np.ndarray | None = None
    components: dict[str, np.ndarray] = field(default_factory=dict)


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


def _refract(
    d: np.ndarray, n: np.ndarray, ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Refract unit ``d`` at unit ``n`` (facing against ``d``) with ``ratio = n1 / n2``; returns (dir, tir)."""
    c = -np.einsum("ij,ij->i", d, n)
    k = 1.0 - ratio * ratio * (1.0 - c * c)
    tir = k < 0
    out = ratio * d + (ratio * c - np.sqrt(np.maximum(k, 0.0)))[:, None] * n
    out[tir] = (d + 2 * c[:, None] * n)[tir]
    return out / np.linalg.norm(out, axis=1, keepdims=True), tir


def _reflect(d: np.ndarray, n: np.ndarray) -> np.ndarray:
    return d - 2.0 * np.einsum("ij,ij->i", d, n)[:, None] * n


SCENE_ETA = 1.5  # refractive index of the background plane and the clutter (plastics, paper, wood)

_PRIMITIVES: dict[str, tuple[trimesh.Trimesh, MeshIntersector]] = {}


@functools.lru_cache(maxsize=1)
def _gaussian_table() -> np.ndarray:
    """Standard normal quantiles at (k + 0.5) / 65536: 16 random bits -> one Gaussian draw (|z| < 4.3)."""
    from scipy.special import ndtri

    return ndtri((np.arange(65536) + 0.5) / 65536).astype(np.float32)


@functools.lru_cache(maxsize=8)
def _rays_f32(camera: Camera) -> np.ndarray:
    """``(H, W, 3)`` float32 pixel rays (cached, read-only)."""
    rays = pixel_rays(camera).astype(np.float32)
    rays.setflags(write=False)
    return rays


@functools.lru_cache(maxsize=8)
def _ray_image(camera: Camera) -> torch.Tensor:
    """``(1, 3, H, W)`` float32 viewing rays of the camera (pppkit.polar.view_directions, cached)."""
    K = torch.from_numpy(camera.K).to(torch.float32)[None]
    return view_directions(K, camera.height, camera.width)


def _primitive(kind: str) -> tuple[trimesh.Trimesh, MeshIntersector]:
    """Unit clutter primitive with its Embree scene (cached per process)."""
    if kind not in _PRIMITIVES:
        mesh = {
            "box": lambda: trimesh.creation.box((1.0, 1.0, 1.0)),
            "sphere": lambda: trimesh.creation.icosphere(3, radius=0.5),
            "cylinder": lambda: trimesh.creation.cylinder(
                radius=0.5, height=1.0, sections=40
            ),
        }[kind]()
        _PRIMITIVES[kind] = (mesh, MeshIntersector(mesh))
    return _PRIMITIVES[kind]


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    return Rotation.from_quat(rng.normal(size=4)).as_matrix()


def upright_rotation(yaw: float, elevation: float, roll: float) -> np.ndarray:
    """Model-to-camera rotation of an object standing on a table (model +z = the table's up).

    The object is turned by ``yaw`` about its up axis, the camera looks at it from ``elevation``
    above the table plane (0: from the side, π/2: from straight above) and is rolled by ``roll``
    about its optical axis. In the camera frame (x right, y down, z forward) the up axis is
    ``Rz(roll) · (0, −cos e, −sin e)``: toward the top of the image and toward the camera.

    Example:
        >>> (upright_rotation(0.0, np.pi / 2, 0.0) @ [0, 0, 1]).round(6) + 0.0   # seen from above
        array([ 0.,  0., -1.])
        >>> (upright_rotation(0.0, 0.0, 0.0) @ [0, 0, 1]).round(6) + 0.0         # from the side
        array([ 0., -1.,  0.])
    """
    tilt = Rotation.from_euler("x", math.pi / 2 + elevation)
    return (Rotation.from_euler("z", roll) * tilt * Rotation.from_euler("z", yaw)).as_matrix()


def _sample_rotation(rng: np.random.Generator, config: SceneConfig) -> np.ndarray:
    if config.rotation == "uniform":
        return _random_rotation(rng)
    yaw = rng.uniform(0.0, 2 * math.pi)
    elevation = rng.uniform(*config.elevation)
    roll = rng.uniform(-config.roll, config.roll)
    return upright_rotation(yaw, elevation, roll)


def sample_scene(
    obj: ObjectModel,
    rng: np.random.Generator,
    camera: Camera = DEFAULT_CAMERA,
    config: SceneConfig = SceneConfig(),
    pose: tuple[np.ndarray, np.ndarray] | None = None,
) -> Scene:
    """Sample the target pose, background plane, environment and clutter of one frame.

    Args:
        obj: the target object.
        rng: numpy generator (the only source of randomness).
        camera: the camera.
        config: sampling parameters.
        pose: fixed ``(R, t)`` instead of a random one.

    Returns:
        A :class:`Scene`.
    """
    if pose is None:
        R = _sample_rotation(rng, config)
        z = rng.uniform(*config.distance)
        m = config.center_margin
        u = rng.uniform(m, 1 - m) * camera.width
        v = rng.uniform(m, 1 - m) * camera.height
        t = z * np.array(
            [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0]
        )
    else:
        R, t = (
            np.asarray(pose[0], dtype=np.float64),
            np.asarray(pose[1], dtype=np.float64).reshape(3),
        )
    radius = obj.radius
    # background plane facing the camera, behind the object's bounding sphere
    axis = rng.normal(size=3)
    axis[2] = 0.0
    axis /= max(np.linalg.norm(axis), 1e-9)
    tilt = rng.uniform(0.0, config.background_tilt)
    normal = Rotation.from_rotvec(axis * tilt).apply(np.array([0.0, 0.0, -1.0]))
    offset = float(normal @ t - (radius + rng.uniform(*config.background_gap)))
    plane_texture = sample_texture(rng, dims=2, scale=(0.02, 0.12))
    plane_texture = replace(
        plane_texture, color_a=np.clip(plane_texture.color_a, 0.1, 0.8)
    )
    plane_light = sample_texture(rng, "noise", dims=2, scale=(0.3, 0.8))
    env = sample_environment(rng, size=config.env_size)
    tex_kind = obj.material.texture
    object_texture = None
    if tex_kind is not None:
        object_texture = sample_texture(
            rng, tex_kind, base=np.asarray(obj.material.albedo), scale=(0.012, 0.03)
        )
    clutter: list[tuple[Body, _Surface]] = []
    n_clutter = int(rng.integers(config.num_clutter[0], config.num_clutter[1] + 1))
    for _ in range(n_clutter):
        kind = str(rng.choice(["box", "sphere", "cylinder"]))
        size = rng.uniform(0.03, 0.09, size=3)
        if kind == "sphere":
            size[:] = size[0]
        r_c = 0.5 * float(np.linalg.norm(size))
        placed = None
        for _try in range(8):
            if rng.random() < config.occluder_prob and t[2] - radius - r_c > 0.15:
                zc = rng.uniform(0.15, t[2] - radius - r_c)
                center = t / t[2] * zc + rng.normal(0.0, 0.6 * radius, 3) * np.array(
                    [1, 1, 0]
                )
            else:
                zc = rng.uniform(0.2, t[2] + radius)
                uc, vc = rng.uniform(0, camera.width), rng.uniform(0, camera.height)
                center = zc * np.array(
                    [(uc - camera.cx) / camera.fx, (vc - camera.cy) / camera.fy, 1.0]
                )
            clear_target = np.linalg.norm(center - t) > radius + r_c
            clear_plane = normal @ center - offset > r_c
            if clear_target and clear_plane:
                placed = center
                break
        if placed is None:
            continue
        mesh, isect = _primitive(kind)
        body = Body(mesh, _random_rotation(rng), placed, size, intersector=isect)
        mat = Material(
            "diffuse",
            eta=SCENE_ETA,
            albedo=tuple(rng.uniform(0.1, 0.8, 3)),
            specular=float(rng.uniform(0.0, 1.0)),
            roughness=float(rng.uniform(0.03, 0.2)),
        )
        clutter.append(
            (
                body,
                _Surface(
                    mat, sample_texture(rng, dims=3) if rng.random() < 0.6 else None
                ),
            )
        )
    return Scene(
        obj,
        R,
        t,
        clutter,
        normal,
        offset,
        plane_texture,
        plane_light,
        env,
        object_texture,
        float(rng.uniform(*config.exposure)),
    )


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


def _trace_far(
    scene: Scene, origins: np.ndarray, dirs: np.ndarray, roughness: float
) -> np.ndarray:
    """Radiance arriving along secondary rays: the background plane if hit, else the environment."""
    out = scene.env.lookup(dirs, roughness)
    nd = dirs @ scene.plane_normal
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (scene.plane_offset - origins @ scene.plane_normal) / nd
    hit = (nd < -1e-6) & (s > 0)
    if hit.any():
        out[hit] = _plane_radiance(scene, origins[hit] + s[hit, None] * dirs[hit])
    return out


def _cast_into_image(
    body: Body, camera: Camera, rays: np.ndarray
) -> tuple[RayHits, np.ndarray]:
    """Cast the pixel rays inside the body's pixel rectangle; return hits and their flat pixel ids."""
    u0, v0, u1, v1 = body.pixel_rect(camera)
    if u1 <= u0 or v1 <= v0:
        empty = cast_rays(body, np.zeros(3), np.zeros((0, 3)))
        return empty, np.zeros(0, np.int64)
    vv, uu = np.mgrid[v0:v1, u0:u1]
    pix = (vv * camera.width + uu).reshape(-1)
    d = rays.reshape(-1, 3)[pix]
    hits = cast_rays(body, np.zeros(3), d)  # primary rays leave the camera centre
    return hits, pix[hits.ray]


def _view_cos_and_albedo(
    material: Material,
    texture: ProceduralTexture | None,
    points_model: np.ndarray,
    normals: np.ndarray,
    d: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``cos`` of the viewing angle ``(N,)`` and the albedo / tint ``(N or 1, 3)`` (texture or material)."""
    cos_v = np.clip(-np.einsum("ij,ij->i", d, normals), 0.0, 1.0)
    if texture is None:
        return cos_v, np.asarray(material.albedo, np.float32)[None]
    return cos_v, texture(points_model)


def _shade_dielectric(
    scene: Scene,
    material: Material,
    texture: ProceduralTexture | None,
    points_model: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    d: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Diffuse + specular radiance (S0) of a plastic/ceramic surface."""
    cos_v, albedo = _view_cos_and_albedo(material, texture, points_model, normals, d)
    F = fresnel_reflectance(cos_v, material.render_ior.real)[:, None].astype(np.float32)
    diffuse = (1.0 - F) * albedo * scene.env.irradiance(normals) / math.pi
    specular = (
        material.specular
        * F
        * _trace_far(scene, points, _reflect(d, normals), material.roughness)
    )
    return diffuse.astype(np.float32), specular.astype(np.float32)


def _shade_metal(
    scene: Scene,
    material: Material,
    texture: ProceduralTexture | None,
    points_model: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    d: np.ndarray,
) -> np.ndarray:
    cos_v, tint = _view_cos_and_albedo(material, texture, points_model, normals, d)
    R = fresnel_reflectance(cos_v, material.render_ior)[:, None].astype(np.float32)
    return (
        tint * R * _trace_far(scene, points, _reflect(d, normals), material.roughness)
    ).astype(np.float32)


def _shade_transparent(
    scene: Scene,
    body: Body,
    material: Material,
    points: np.ndarray,
    normals: np.ndarray,
    d: np.ndarray,
    max_interfaces: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Transmitted background (traced through every interface), front reflection, transmitted DOLP.

    The s and p transmittances are multiplied over the interfaces (as if their planes of incidence
    were aligned), giving the DOLP ``(T_p - T_s) / (T_p + T_s)`` of the transmitted light, with the
    diffuse-like AOLP of the front surface.
    """
    eta = material.render_ior.real
    cos_v = np.clip(-np.einsum("ij,ij->i", d, normals), 0.0, 1.0)
    rs0, rp0 = fresnel_rs_rp(cos_v, eta)
    F = (0.5 * (rs0 + rp0))[:, None].astype(np.float32)
    specular = F * _trace_far(scene, points, _reflect(d, normals), material.roughness)
    t_s, t_p = 1.0 - rs0, 1.0 - rp0
    absorb = np.ones((len(d), 3))
    ray_d, _ = _refract(d, normals, 1.0 / eta)
    ray_o = points.copy()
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
        absorb[idx[was_inside]] *= transmit_per_cm[None] ** (
            path[was_inside][:, None] / 0.01
        )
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
    dolp_t = np.clip((t_p - t_s) / np.maximum(t_p + t_s, 1e-12), 0.0, 1.0).astype(
        np.float32
    )
    return transmitted.astype(np.float32), specular.astype(np.float32), dolp_t


def _bbox(pixels: np.ndarray, width: int) -> np.ndarray:
    """``(4,)`` xywh box of flat pixel indices (-1s when there are none)."""
    ys, xs = np.divmod(pixels, width)
    if len(xs) == 0:
        return np.array([-1, -1, -1, -1], dtype=np.int64)
    return np.array(
        [xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1],
        dtype=np.int64,
    )


@functools.lru_cache(maxsize=1)
def _blas_threads() -> Any:
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _one_blas_thread(fn: Any) -> Any:
    """Run ``fn`` with one BLAS thread.

    The simulator's BLAS calls are ``(N, 3) @ (3, 3)`` products that threads do not speed up,
    while the idle threads' spin-waiting cost ~30 % more CPU per frame and take the cores of
    parallel render workers.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _blas_threads().limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper


@_one_blas_thread
def render_scene(
    scene: Scene,
    rng: np.random.Generator,
    camera: Camera = DEFAULT_CAMERA,
    config: SceneConfig = SceneConfig(),
    return_components: bool = False,
) -> Frame:
    """Ray cast and shade a sampled scene into a :class:`Frame` (noise drawn from ``rng``)."""
    H, W = camera.height, camera.width
    rays = pixel_rays(camera)
    flat_rays = rays.reshape(-1, 3)
    n_pix = H * W
    # background plane everywhere (every pixel ray hits a plane tilted less than 90 deg - half FOV)
    nd = flat_rays @ scene.plane_normal
    plane_range = np.where(
        nd < -1e-9, scene.plane_offset / np.minimum(nd, -1e-9), np.inf
    )
    obj = scene.obj
    target = Body(
        obj.mesh,
        scene.R,
        scene.t,
        intersector=obj.intersector,
        radius=obj.radius,
    )
    bodies = [target] + [b for b, _ in scene.clutter]
    hits_per_body = [_cast_into_image(body, camera, rays) for body in bodies]
    t_hits, t_pix = hits_per_body[0]
    while True:
        depth_range = plane_range.copy()
        label = np.zeros(n_pix, np.int32)  # 0 background, 1 target, 2 + i clutter i
        for i, (hits, pix) in enumerate(hits_per_body):
            closer = hits.dist < depth_range[pix]
            depth_range[pix[closer]] = hits.dist[closer]
            label[pix[closer]] = i + 1
        occluders = np.unique(label[t_pix])
        occluders = occluders[occluders >= 2] - 2
        if len(occluders) == 0 or (label[t_pix] == 1).mean() >= config.min_visib_fract:
            break
        # too much occlusion: drop the occluding clutter (deterministic) and composite again
        keep_c = [
            c for c in range(len(scene.clutter)) if c not in set(occluders.tolist())
        ]
        scene = replace(scene, clutter=[scene.clutter[c] for c in keep_c])
        hits_per_body = [hits_per_body[0]] + [hits_per_body[c + 1] for c in keep_c]
    mask = np.zeros(n_pix, bool)
    mask[t_pix] = True
    visib = label == 1

    # the background plane everywhere first; surfaces in front overwrite their pixels. Maps are
    # channel-first (3, H*W): the forward model runs ~25 % faster on contiguous channels
    normals_map = np.empty((3, n_pix), np.float32)
    normals_map[:] = scene.plane_normal[:, None]
    plane_pts = _rays_f32(camera) * np.minimum(plane_range, 1e3).astype(
        np.float32
    ).reshape(H, W, 1)
    diffuse = _plane_radiance_image(scene, plane_pts).reshape(3, n_pix)
    specular = np.zeros((3, n_pix), np.float32)

    # target
    keep = visib[t_pix]
    t_sel, pix = np.nonzero(keep)[0], t_pix[keep]
    n_t = t_hits.normals[t_sel]
    d_t = flat_rays[pix]
    backfacing = np.einsum("ij,ij->i", n_t, d_t) > 0
    n_t[
        backfacing
    ] *= -1.0  # open meshes seen from inside: the visible side faces the camera
    pts_cam = d_t * t_hits.dist[t_sel, None]
    pts_model = t_hits.points_model[t_sel]
    mat = obj.material
    normals_map[:, pix] = n_t.T
    if mat.kind == "diffuse":
        diffuse[:, pix], specular[:, pix] = (
            x.T
            for x in _shade_dielectric(
                scene, mat, scene.object_texture, pts_model, pts_cam, n_t, d_t
            )
        )
    elif mat.kind == "metal":
        diffuse[:, pix] = 0.0  # conductors: no body reflection
        specular[:, pix] = _shade_metal(
            scene, mat, scene.object_texture, pts_model, pts_cam, n_t, d_t
        ).T
    else:
        transmitted, reflected, transmitted_dolp = _shade_transparent(
            scene, target, mat, pts_cam, n_t, d_t, config.max_interfaces
        )
        diffuse[:, pix], specular[:, pix] = transmitted.T, reflected.T

    # clutter
    for i, (body, surf) in enumerate(scene.clutter):
        hits, cpix = hits_per_body[i + 1]
        sel = label[cpix] == i + 2
        cpix = cpix[sel]
        n_c = hits.normals[sel]
        d_c = flat_rays[cpix]
        pts_c = d_c * hits.dist[sel, None]
        normals_map[:, cpix] = n_c.T
        diffuse[:, cpix], specular[:, cpix] = (
            x.T
            for x in _shade_dielectric(
                scene,
                surf.material,
                surf.texture,
                hits.points_model[sel] * body.scale,
                pts_c,
                n_c,
                d_c,
            )
        )

    # polarisation (pppkit.polar forward model). Background and clutter: dielectric of index
    # SCENE_ETA with the Fresnel DOLPs; the target: its own index (complex for metals, and the
    # traced transmission DOLP for transparent objects), evaluated on its bounding rectangle.
    to_img = lambda a: torch.from_numpy(a.reshape(-1, H, W))[None]
    n_img, v_img = to_img(normals_map), _ray_image(camera)
    d_img, s_img = to_img(diffuse), to_img(specular)
    # the forward model is per pixel: 8 horizontal strips stay in cache (identical result)
    rows = -(-H // 8)
    stokes = torch.cat(
        [
            polarisation_stokes(
                *(x[..., r : r + rows, :] for x in (n_img, v_img)),
                SCENE_ETA,
                *(x[..., r : r + rows, :] for x in (d_img, s_img)),
            )
            for r in range(0, H, rows)
        ],
        dim=-2,
    )
    dolp_maps = {}
    if return_components:
        zen_full = torch.arccos(
            torch.clamp(-(n_img * v_img).sum(1, keepdim=True), 0.0, 1.0)
        )
        dolp_maps = {
            "diffuse_dolp": dolp_diffuse(zen_full, SCENE_ETA),
            "specular_dolp": dolp_specular(zen_full, SCENE_ETA),
        }
    if len(pix):
        ys, xs = pix // W, pix % W
        y0, y1, x0, x1 = (
            int(ys.min()),
            int(ys.max()) + 1,
            int(xs.min()),
            int(xs.max()) + 1,
        )
        crop = lambda t: t[..., y0:y1, x0:x1]
        zen = torch.arccos(
            torch.clamp(-(crop(n_img) * crop(v_img)).sum(1, keepdim=True), 0.0, 1.0)
        )
        ior = mat.render_ior
        if mat.kind == "metal":
            spec_dolp = dolp_specular_complex(zen, ior.real, ior.imag)
        else:
            spec_dolp = dolp_specular(zen, ior.real)
        diff_dolp = dolp_diffuse(zen, max(ior.real, 1.0 + 1e-6))
        if mat.kind == "transparent":
            local = torch.from_numpy(
                ((ys - y0) * (x1 - x0) + (xs - x0)).astype(np.int64)
            )
            diff_dolp = diff_dolp.reshape(-1).clone()
            diff_dolp[local] = torch.from_numpy(transmitted_dolp)
            diff_dolp = diff_dolp.view(1, 1, y1 - y0, x1 - x0)
        st_t = polarisation_stokes(
            crop(n_img),
            crop(v_img),
            SCENE_ETA,
            crop(d_img),
            crop(s_img),
            specular_dolp=spec_dolp,
            diffuse_dolp=diff_dolp,
        )
        sel = torch.from_numpy(visib.reshape(H, W)[y0:y1, x0:x1])
        stokes[..., y0:y1, x0:x1] = torch.where(sel, st_t, crop(stokes))
        for key, value in (("diffuse_dolp", diff_dolp), ("specular_dolp", spec_dolp)):
            if key in dolp_maps:
                dolp_maps[key][..., y0:y1, x0:x1] = torch.where(
                    sel, value, crop(dolp_maps[key])
                )
    quad = intensities_from_stokes(stokes)[0].numpy()  # (4, 3, H, W)

    # sensor: auto exposure, saturation, shot + read noise, quantisation
    s0_half = (
        stokes[0, 0, :, ::2, ::2].numpy().mean(axis=0) * 0.5
    )  # exposure metering on a 1/4 subsample
    gain = scene.exposure / max(float(np.percentile(s0_half, 99.0)), 1e-6)
    signal = quad  # a fresh array (intensities_from_stokes): modified in place below
    levels = float(2**config.bits - 1) if config.bits else 1.0
    # in output levels x: electrons e = x * full_well / levels, and the shot + read noise
    # sigma_e = sqrt(e + read^2) (Gaussian approximation) is sqrt(x * a + (read * a)^2) levels
    a = np.float32(levels / config.full_well)
    b = np.float32((config.read_noise * levels / config.full_well) ** 2)
    draws = None
    if config.noise:  # 16 random bits per value, 4 per raw 64-bit draw (2x faster than integers())
        raw_bits = rng.bit_generator.random_raw(-(-signal.size // 4))
        draws = raw_bits.view(np.uint16)[: signal.size].reshape(signal.shape)
    table = _gaussian_table()
    for k in range(len(signal)):  # one polarised image at a time: stays in cache
        img = signal[k]
        img *= np.float32(gain * levels)
        if config.noise:
            sigma = img * a
            np.maximum(sigma, 0.0, out=sigma)  # rounding can leave -1e-7 radiance
            sigma += b
            np.sqrt(sigma, out=sigma)
            noise = np.take(table, draws[k])
            noise *= sigma
            img += noise
        np.clip(img, 0.0, levels, out=img)  # saturation
        if config.bits:
            np.rint(img, out=img)
            img /= np.float32(levels)
    raw = None
    if config.mosaic is not None:
        from pppkit.polar import mosaic

        raw = mosaic(torch.from_numpy(signal)[None], config.mosaic)[0, 0].numpy()

    depth = (depth_range * flat_rays[:, 2]).astype(np.float32).reshape(H, W)
    nocs = np.zeros((n_pix, 3), np.float32)
    nocs[pix] = (pts_model / obj.extents[None].astype(np.float64) + 0.5).astype(
        np.float32
    )
    normals_out = np.zeros((n_pix, 3), np.float32)
    normals_out[pix] = n_t
    mask2, visib2 = mask.reshape(H, W), visib.reshape(H, W)
    n_all, n_vis = int(mask.sum()), int(visib.sum())
    components = {}
    if return_components:
        components = {
            "diffuse": to_img(diffuse)[0].numpy(),
            "specular": to_img(specular)[0].numpy(),
            "stokes": stokes[0].numpy(),
            "diffuse_dolp": dolp_maps["diffuse_dolp"][0, 0].numpy(),
            "specular_dolp": dolp_maps["specular_dolp"][0, 0].numpy(),
            "gain": np.float32(gain),
        }
    return Frame(
        quad=signal,
        depth=depth,
        mask=mask2,
        mask_visib=visib2,
        normals=normals_out.reshape(H, W, 3).transpose(2, 0, 1).copy(),
        nocs=nocs.reshape(H, W, 3).transpose(2, 0, 1).copy(),
        R=scene.R.copy(),
        t=scene.t.copy(),
        K=camera.K,
        obj_id=obj.obj_id,
        eta=float(obj.eta),
        bbox_obj=_bbox(t_pix, W),
        bbox_visib=_bbox(pix, W),
        px_count_all=n_all,
        px_count_visib=n_vis,
        visib_fract=float(n_vis / n_all) if n_all else 0.0,
        bits=config.bits,
        raw=raw,
        components=components,
    )


def render_frame(
    obj: ObjectModel | str,
    seed: int | tuple[int, ...] = 0,
    *,
    camera: Camera = DEFAULT_CAMERA,
    config: SceneConfig | None = None,
    pose: tuple[np.ndarray, np.ndarray] | None = None,
    return_components: bool = False,
) -> Frame:
    """Render one simulated polarimetric frame of an object.

    Args:
        obj: an :class:`~pppkit.data.zoo.ObjectModel` or a zoo name.
        seed: integer or tuple of integers (e.g. ``(seed, obj_id, im_id)``); same seed, same bytes.
        camera: the camera (default: the paper's 612x512 polarisation camera).
        config: scene and sensor parameters (:class:`SceneConfig`).
        pose: fixed GT ``(R (3, 3), t (3,))`` instead of a random pose.
        return_components: also return the noise-free diffuse/specular radiance and Stokes maps.

    Returns:
        The :class:`Frame`.

    Example:
        >>> f = render_frame("cup", seed=0, camera=DEFAULT_CAMERA.scaled(0.25))
        >>> f.quad.shape, f.normals.shape, f.mask_visib.dtype
        ((4, 3, 128, 153), (3, 128, 153), dtype('bool'))
    """
    if isinstance(obj, str):
        obj = get_object(obj)
    config = config or SceneConfig()
    seq = np.random.SeedSequence(list(seed) if isinstance(seed, tuple) else int(seed))
    scene_rng, noise_rng = (np.random.default_rng(s) for s in seq.spawn(2))
    scene = sample_scene(obj, scene_rng, camera, config, pose)
    return render_scene(scene, noise_rng, camera, config, return_components)
