"""pppkit.sim: the polarimetric ray-cast simulator (objects, scenes, shading, polarisation, sensor).

Layers, each a module with one job: :mod:`~pppkit.sim.camera`, :mod:`~pppkit.sim.mesh`,
:mod:`~pppkit.sim.raycast`, :mod:`~pppkit.sim.materials`, :mod:`~pppkit.sim.zoo`,
:mod:`~pppkit.sim.environment`, :mod:`~pppkit.sim.scene` (sampling),
:mod:`~pppkit.sim.compositing` (visibility), :mod:`~pppkit.sim.shading` (radiance),
:mod:`~pppkit.sim.polarisation` (Stokes), :mod:`~pppkit.sim.sensor` and
:mod:`~pppkit.sim.render` (the orchestration). It imports nothing from :mod:`pppkit.data`, which
writes and reads datasets of its frames.
"""

from __future__ import annotations

from .camera import DEFAULT_CAMERA, Camera, pixel_rays
from .compositing import Visibility, cast_into_image, composite, nearest_surface
from .environment import Environment, ProceduralTexture, sample_environment, sample_texture
from .materials import MATERIAL_KINDS, Material
from .mesh import corner_normals
from .polarisation import stokes_image
from .raycast import Body, MeshIntersector, RayHits, cast_rays
from .render import RENDERER_VERSION, Frame, pixel_box, render_frame, render_scene
from .scene import SCENE_ETA, Scene, SceneConfig, Surface, sample_scene, upright_rotation
from .sensor import auto_exposure_gain, expose, mosaic_raw
from .shading import ShadedImage, SurfacePoints, fresnel_reflectance, fresnel_rs_rp, shade_image, shade_surface
from .zoo import (
    OBJECT_MATERIALS,
    OBJECT_NAMES,
    PRIOR_INTERFACES,
    ObjectModel,
    get_object,
    object_from_mesh,
    resolve_objects,
)

__all__ = [
    "DEFAULT_CAMERA",
    "MATERIAL_KINDS",
    "OBJECT_MATERIALS",
    "OBJECT_NAMES",
    "PRIOR_INTERFACES",
    "RENDERER_VERSION",
    "SCENE_ETA",
    "Body",
    "Camera",
    "Environment",
    "Frame",
    "Material",
    "MeshIntersector",
    "ObjectModel",
    "ProceduralTexture",
    "RayHits",
    "Scene",
    "SceneConfig",
    "ShadedImage",
    "SurfacePoints",
    "Surface",
    "Visibility",
    "auto_exposure_gain",
    "cast_into_image",
    "cast_rays",
    "composite",
    "corner_normals",
    "expose",
    "fresnel_reflectance",
    "fresnel_rs_rp",
    "get_object",
    "mosaic_raw",
    "nearest_surface",
    "object_from_mesh",
    "pixel_box",
    "pixel_rays",
    "render_frame",
    "render_scene",
    "resolve_objects",
    "sample_environment",
    "sample_scene",
    "sample_texture",
    "shade_image",
    "shade_surface",
    "stokes_image",
    "upright_rotation",
]
