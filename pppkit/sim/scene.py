"""Scene sampling of the simulator: the target's pose, the background plane, the environment and the clutter.

Every draw comes from one numpy generator in a fixed order (pose, background, environment, object
texture, clutter, exposure), so a seed gives the same scene on every machine.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from .camera import DEFAULT_CAMERA, Camera
from .environment import Environment, ProceduralTexture, sample_environment, sample_texture
from .materials import Material
from .raycast import Body, MeshIntersector
from .zoo import OBJECT_NAMES, ObjectModel, get_object

__all__ = ["SCENE_ETA", "Scene", "SceneConfig", "Surface", "sample_scene", "upright_rotation"]

SCENE_ETA = 1.5  # refractive index of the background plane and the clutter (plastics, paper, wood)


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
        companions: zoo names of annotated objects placed in every frame as occluders of the
            target (random rotation, on its line of sight, clear of it; drawn after everything
            else, so an empty tuple leaves every scene as it was). Their poses are
            ``Frame.companions``; their maps come from :func:`pppkit.data.annotate_dataset`.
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
    companions: tuple[str, ...] = ()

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
            raise TypeError(f"config must be a SceneConfig, a mapping or None, got {type(config).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(config) - known)
        if unknown:
            raise ValueError(f"unknown SceneConfig keys {unknown}; known: {sorted(known)}")
        # sequences (lists, Hydra ListConfig) -> tuples so the config stays hashable and frozen
        cfg = {k: v if isinstance(v, (str, int, float, bool)) or v is None else tuple(v) for k, v in config.items()}
        return cls(**cfg)

    def __post_init__(self) -> None:
        if self.bits not in (0, 8, 16):
            raise ValueError(f"bits must be 0, 8 or 16, got {self.bits}")
        if not 0 < self.distance[0] <= self.distance[1]:
            raise ValueError(f"distance must be an increasing positive range, got {self.distance}")
        if self.rotation not in ("uniform", "upright"):
            raise ValueError(f"rotation must be 'uniform' or 'upright', got {self.rotation!r}")
        if not -math.pi / 2 <= self.elevation[0] <= self.elevation[1] <= math.pi / 2:
            raise ValueError(f"elevation must be an increasing range in [-pi/2, pi/2], got {self.elevation}")
        unknown = [c for c in self.companions if c not in OBJECT_NAMES]
        if unknown:
            raise ValueError(f"companions must be zoo names {OBJECT_NAMES}, got {unknown}")


@dataclass
class Surface:
    """Shading description of a clutter or background surface (``obj_id``: of an annotated companion, else None)."""

    material: Material
    texture: ProceduralTexture | None
    obj_id: int | None = None


@dataclass
class Scene:
    """A sampled scene: target pose, clutter bodies, background plane, environment."""

    obj: ObjectModel
    R: np.ndarray
    t: np.ndarray
    clutter: list[tuple[Body, Surface]]
    plane_normal: np.ndarray  # unit, facing the camera (n_z < 0)
    plane_offset: float  # plane: n . x = offset (< 0)
    plane_texture: ProceduralTexture
    plane_light: ProceduralTexture
    env: Environment
    object_texture: ProceduralTexture | None
    exposure: float


_PRIMITIVES: dict[str, tuple[trimesh.Trimesh, MeshIntersector]] = {}


def _primitive(kind: str) -> tuple[trimesh.Trimesh, MeshIntersector]:
    """Unit clutter primitive with its Embree scene (cached per process)."""
    if kind not in _PRIMITIVES:
        mesh = {
            "box": lambda: trimesh.creation.box((1.0, 1.0, 1.0)),
            "sphere": lambda: trimesh.creation.icosphere(3, radius=0.5),
            "cylinder": lambda: trimesh.creation.cylinder(radius=0.5, height=1.0, sections=40),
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


def _pixel_ray(camera: Camera, u: float, v: float) -> np.ndarray:
    """Camera-frame ray ``(3,)`` through pixel ``(u, v)`` with unit depth (``z = 1``)."""
    return np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])


def _sample_pose(
    rng: np.random.Generator, camera: Camera, config: SceneConfig, pose: tuple[np.ndarray, np.ndarray] | None
) -> tuple[np.ndarray, np.ndarray]:
    """The target's ``(R (3, 3), t (3,))``: ``pose`` as given, or a rotation and a centre in the image's margin."""
    if pose is not None:
        return np.asarray(pose[0], dtype=np.float64), np.asarray(pose[1], dtype=np.float64).reshape(3)
    R = _sample_rotation(rng, config)
    z = rng.uniform(*config.distance)
    m = config.center_margin
    u = rng.uniform(m, 1 - m) * camera.width
    v = rng.uniform(m, 1 - m) * camera.height
    return R, z * _pixel_ray(camera, u, v)


def _sample_background(
    rng: np.random.Generator, t: np.ndarray, radius: float, config: SceneConfig
) -> tuple[np.ndarray, float, ProceduralTexture, ProceduralTexture]:
    """Background plane facing the camera behind the target's bounding sphere: normal, offset, texture, light."""
    axis = rng.normal(size=3)
    axis[2] = 0.0
    axis /= max(np.linalg.norm(axis), 1e-9)
    tilt = rng.uniform(0.0, config.background_tilt)
    normal = Rotation.from_rotvec(axis * tilt).apply(np.array([0.0, 0.0, -1.0]))
    offset = float(normal @ t - (radius + rng.uniform(*config.background_gap)))
    texture = sample_texture(rng, dims=2, scale=(0.02, 0.12))
    texture = replace(texture, color_a=np.clip(texture.color_a, 0.1, 0.8))
    light = sample_texture(rng, "noise", dims=2, scale=(0.3, 0.8))
    return normal, offset, texture, light


def _object_texture(rng: np.random.Generator, obj: ObjectModel) -> ProceduralTexture | None:
    """The target's texture of its material's kind (None for untextured materials)."""
    kind = obj.material.texture
    if kind is None:
        return None
    return sample_texture(rng, kind, base=np.asarray(obj.material.albedo), scale=(0.012, 0.03))


def _place_clutter(
    rng: np.random.Generator,
    t: np.ndarray,
    radius: float,
    r_c: float,
    plane: tuple[np.ndarray, float],
    camera: Camera,
    config: SceneConfig,
) -> np.ndarray | None:
    """Centre ``(3,)`` of a clutter object of radius ``r_c`` clear of the target and the plane (None: no room).

    With probability ``occluder_prob`` a try puts it on the target's line of sight, else anywhere
    in the view between 0.2 m and the target's far side; eight tries.
    """
    normal, offset = plane
    for _try in range(8):
        if rng.random() < config.occluder_prob and t[2] - radius - r_c > 0.15:
            zc = rng.uniform(0.15, t[2] - radius - r_c)
            center = t / t[2] * zc + rng.normal(0.0, 0.6 * radius, 3) * np.array([1, 1, 0])
        else:
            zc = rng.uniform(0.2, t[2] + radius)
            uc, vc = rng.uniform(0, camera.width), rng.uniform(0, camera.height)
            center = zc * _pixel_ray(camera, uc, vc)
        clear_target = np.linalg.norm(center - t) > radius + r_c
        clear_plane = normal @ center - offset > r_c
        if clear_target and clear_plane:
            return center
    return None


def _sample_clutter(
    rng: np.random.Generator,
    t: np.ndarray,
    radius: float,
    plane: tuple[np.ndarray, float],
    camera: Camera,
    config: SceneConfig,
) -> list[tuple[Body, Surface]]:
    """Boxes, spheres and cylinders of random size, pose and plastic-like material around the target."""
    clutter: list[tuple[Body, Surface]] = []
    n_clutter = int(rng.integers(config.num_clutter[0], config.num_clutter[1] + 1))
    for _ in range(n_clutter):
        kind = str(rng.choice(["box", "sphere", "cylinder"]))
        size = rng.uniform(0.03, 0.09, size=3)
        if kind == "sphere":
            size[:] = size[0]
        placed = _place_clutter(rng, t, radius, 0.5 * float(np.linalg.norm(size)), plane, camera, config)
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
        clutter.append((body, Surface(mat, sample_texture(rng, dims=3) if rng.random() < 0.6 else None)))
    return clutter


def _sample_companions(
    rng: np.random.Generator,
    t: np.ndarray,
    radius: float,
    plane: tuple[np.ndarray, float],
    camera: Camera,
    config: SceneConfig,
) -> list[tuple[Body, Surface]]:
    """The annotated companions of ``config.companions``, each placed as an occluder of the target (None: no room)."""
    out: list[tuple[Body, Surface]] = []
    for name in config.companions:
        comp = get_object(name)
        always = replace(config, occluder_prob=1.0)
        center = _place_clutter(rng, t, radius, comp.radius, plane, camera, always)
        R = _random_rotation(rng)  # drawn either way: a companion without room changes no later draw
        if center is None:
            continue
        body = Body(comp.mesh, R, center, intersector=comp.intersector, radius=comp.radius)
        out.append((body, Surface(comp.material, None, obj_id=comp.obj_id)))
    return out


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

    Example:
        >>> from pppkit.sim import get_object
        >>> scene = sample_scene(get_object("cup"), np.random.default_rng(0))
        >>> bool(0.25 <= scene.t[2] <= 0.5), scene.plane_normal[2] < 0
        (True, np.True_)
    """
    R, t = _sample_pose(rng, camera, config, pose)
    radius = obj.radius
    normal, offset, plane_texture, plane_light = _sample_background(rng, t, radius, config)
    env = sample_environment(rng, size=config.env_size)
    object_texture = _object_texture(rng, obj)
    clutter = _sample_clutter(rng, t, radius, (normal, offset), camera, config)
    exposure = float(rng.uniform(*config.exposure))
    clutter += _sample_companions(rng, t, radius, (normal, offset), camera, config)
    return Scene(obj, R, t, clutter, normal, offset, plane_texture, plane_light, env, object_texture, exposure)
