"""Render orchestration of the simulator: one posed object in a lit, textured, cluttered scene -> a :class:`Frame`.

Per frame: scene depth, full and visible masks, camera-frame normals, NOCS, GT pose, boxes,
visible fraction, and the polarisation quadruplet made by :func:`pppkit.polar.polarisation_stokes`
from per-pixel diffuse and specular radiance with each material's DOLP, then exposure, shot and
read noise and quantisation. The steps live in their own modules: :mod:`~pppkit.sim.scene`
(sampling), :mod:`~pppkit.sim.compositing` (visibility), :mod:`~pppkit.sim.shading` (radiance),
:mod:`~pppkit.sim.polarisation` (Stokes) and :mod:`~pppkit.sim.sensor`. See ``docs/simulator.md``
for what is modelled and what approximated.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from pppkit.polar import intensities_from_stokes

from .camera import DEFAULT_CAMERA, Camera, pixel_rays
from .compositing import Visibility, composite
from .polarisation import stokes_image
from .scene import Scene, SceneConfig, sample_scene
from .sensor import auto_exposure_gain, expose, mosaic_raw
from .shading import ShadedImage, shade_image
from .zoo import ObjectModel, get_object

__all__ = ["RENDERER_VERSION", "Frame", "pixel_box", "render_frame", "render_scene"]


#: Version of what the renderer draws, stored in every dataset fingerprint: raise it with any change
#: that alters rendered bytes, so datasets rendered before the change are not silently reused.
RENDERER_VERSION = 1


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
        companions: the annotated companions kept in the frame (``SceneConfig.companions``), each
            ``{"obj_id", "R" (3, 3), "t" (3,)}``; the maps above are the target's only.
        components: per-pixel noise-free parts when ``return_components``: ``diffuse``, ``specular``
            (3, H, W) radiance, ``albedo`` (3, H, W) of the target (its texture or material; 0
            elsewhere), ``diffuse_dolp``, ``specular_dolp`` (H, W), ``stokes`` (3, 3, H, W), ``gain``.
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
    companions: list[dict[str, Any]] = field(default_factory=list)
    components: dict[str, np.ndarray] = field(default_factory=dict)


def pixel_box(pixels: np.ndarray, width: int) -> np.ndarray:
    """``(4,)`` int64 xywh box of flat pixel indices ``(n,)`` of an image ``width`` wide (-1s when there are none)."""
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


def _ground_truth(vis: Visibility, shaded: ShadedImage, camera: Camera) -> dict[str, Any]:
    """The :class:`Frame` fields of the ground truth: depth, masks, normals, NOCS, pose, boxes, counts."""
    H, W = camera.height, camera.width
    obj, pix = vis.scene.obj, shaded.pix
    depth = (vis.depth_range * pixel_rays(camera).reshape(-1, 3)[:, 2]).astype(np.float32).reshape(H, W)
    nocs = np.zeros((H * W, 3), np.float32)
    nocs[pix] = (shaded.target_points / obj.extents[None].astype(np.float64) + 0.5).astype(np.float32)
    normals = np.zeros((H * W, 3), np.float32)
    normals[pix] = shaded.target_normals
    n_all, n_vis = int(vis.mask.sum()), int(vis.visib.sum())
    return {
        "depth": depth,
        "mask": vis.mask.reshape(H, W),
        "mask_visib": vis.visib.reshape(H, W),
        "normals": normals.reshape(H, W, 3).transpose(2, 0, 1).copy(),
        "nocs": nocs.reshape(H, W, 3).transpose(2, 0, 1).copy(),
        "R": vis.scene.R.copy(),
        "t": vis.scene.t.copy(),
        "K": camera.K,
        "obj_id": obj.obj_id,
        "eta": float(obj.eta),
        "bbox_obj": pixel_box(vis.hits[0][1], W),
        "bbox_visib": pixel_box(pix, W),
        "px_count_all": n_all,
        "px_count_visib": n_vis,
        "visib_fract": float(n_vis / n_all) if n_all else 0.0,
        "companions": [
            {"obj_id": int(surf.obj_id), "R": body.R.copy(), "t": body.t.copy()}
            for body, surf in vis.scene.clutter
            if surf.obj_id is not None
        ],
    }


def _target_albedo(scene: Scene, shaded: ShadedImage, camera: Camera) -> np.ndarray:
    """``(3, H, W)`` float32 albedo (metals, glass: tint) of the visible target: its texture or its material's; 0 elsewhere."""
    out = np.zeros((3, camera.height * camera.width), np.float32)
    texture = scene.object_texture
    colour = np.asarray(scene.obj.material.albedo, np.float32)[None]
    out[:, shaded.pix] = (colour if texture is None else texture(shaded.target_points)).T
    return out.reshape(3, camera.height, camera.width)


def _components(
    scene: Scene,
    shaded: ShadedImage,
    stokes: torch.Tensor,
    dolp_maps: dict[str, torch.Tensor],
    gain: float,
    camera: Camera,
) -> dict[str, np.ndarray]:
    """The noise-free parts of a frame (``Frame.components``)."""
    H, W = camera.height, camera.width
    return {
        "diffuse": shaded.diffuse.reshape(-1, H, W),
        "specular": shaded.specular.reshape(-1, H, W),
        "albedo": _target_albedo(scene, shaded, camera),
        "stokes": stokes[0].numpy(),
        "diffuse_dolp": dolp_maps["diffuse_dolp"][0, 0].numpy(),
        "specular_dolp": dolp_maps["specular_dolp"][0, 0].numpy(),
        "gain": np.float32(gain),
    }


@_one_blas_thread
def render_scene(
    scene: Scene,
    rng: np.random.Generator,
    camera: Camera = DEFAULT_CAMERA,
    config: SceneConfig = SceneConfig(),
    return_components: bool = False,
) -> Frame:
    """Ray cast and shade a sampled scene into a :class:`Frame` (noise drawn from ``rng``).

    Example:
        >>> from pppkit.sim import get_object, sample_scene
        >>> cam = DEFAULT_CAMERA.scaled(0.1)
        >>> scene = sample_scene(get_object("can"), np.random.default_rng(0), cam)
        >>> render_scene(scene, np.random.default_rng(1), cam).quad.shape
        (4, 3, 51, 61)
    """
    vis = composite(scene, camera, config.min_visib_fract)
    shaded = shade_image(vis, camera, config.max_interfaces)
    stokes, dolp_maps = stokes_image(shaded, vis.visib, scene.obj.material, camera, return_components)
    gain = auto_exposure_gain(stokes, vis.scene.exposure)
    quad = intensities_from_stokes(stokes)[0].numpy()  # (4, 3, H, W), a fresh array: exposed in place
    quad = expose(
        quad,
        gain,
        rng,
        bits=config.bits,
        noise=config.noise,
        full_well=config.full_well,
        read_noise=config.read_noise,
    )
    return Frame(
        quad=quad,
        **_ground_truth(vis, shaded, camera),
        bits=config.bits,
        raw=None if config.mosaic is None else mosaic_raw(quad, config.mosaic),
        components=_components(scene, shaded, stokes, dolp_maps, gain, camera) if return_components else {},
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
        obj: an :class:`~pppkit.sim.zoo.ObjectModel` or a zoo name.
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
