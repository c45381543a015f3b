"""Ground-truth maps from meshes and poses: visible masks, camera-frame normals and NOCS of the annotated objects.

For a dataset with intrinsics (``scene_camera.json``), poses (``scene_gt.json``) and meshes
(``models/obj_{obj_id:06d}.ply``), :func:`annotate_dataset` casts every pixel's ray at every
annotated object with the simulator's Embree ray caster (:func:`pppkit.sim.cast_into_image`),
keeps the nearest hit per pixel (so annotated objects occlude each other) and writes, per instance,
the maps in the layout's encodings (:mod:`pppkit.data.layout`): ``mask/`` (full), ``mask_visib/``,
``gt_normals_visib/`` (camera frame, facing the camera) and ``gt_nocs_visib/`` (the mesh's
bounding box mapped to [0, 1]), and it fills ``scene_gt_info.json`` (boxes, pixel counts, visible
fraction). :func:`annotate_frame` is the same for one frame, in memory.

Objects that are not annotated cannot occlude in these maps: with ``use_depth`` a measured depth
map per frame (``depth/{im_id:06d}.png``, BOP units) removes the pixels where something is
``depth_tolerance`` or more in front of the annotated surface.

Each scene folder keeps a record per annotated frame, ``.annotate/{im_id:06d}.json`` (the files it
wrote and a key of the poses, camera, meshes and settings): a re-run skips frames whose key is
unchanged, re-annotates the others, and refuses to overwrite map files it has no record of.
"""

from __future__ import annotations

import hashlib
import json
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import trimesh
from tqdm.auto import tqdm

from pppkit._errors import MissingFileError
from pppkit._units import metres_per_unit
from pppkit.io import load_scene_camera, load_scene_gt, save_scene_gt_info
from pppkit.io.atomic import atomic_path
from pppkit.sim import Body, Camera, MeshIntersector, cast_into_image, nearest_surface, pixel_box, pixel_rays

from .layout import (
    ANGLE_SUFFIXES,
    DEPTH_DIR,
    MASK_DIR,
    MASK_VISIB_DIR,
    NOCS_DIR,
    NORMALS_DIR,
    POL_DIR,
    encode_nocs,
    encode_normals,
    read_image,
    write_json_atomic,
    write_png,
)

__all__ = [
    "ANNOTATE_DIR",
    "DEPTH_TOLERANCE",
    "AnnotationModel",
    "InstanceMaps",
    "annotate_dataset",
    "annotate_frame",
    "compare_maps",
    "load_annotation_models",
]

ANNOTATE_DIR = ".annotate"  # per-frame records of what pppkit-annotate wrote
DEPTH_TOLERANCE = 0.015  # metres: the BOP toolkit's visibility tolerance (15 mm)
_MAP_DIRS = (MASK_DIR, MASK_VISIB_DIR, NORMALS_DIR, NOCS_DIR)
_VERSION = 1  # of what annotate_frame computes: part of every record's key


@dataclass(frozen=True)
class AnnotationModel:
    """A mesh in the model frame of its poses (metres), with its Embree scene and its NOCS box.

    Attributes:
        obj_id: BOP object id.
        mesh: triangle mesh, metres, in the frame of ``cam_R_m2c`` / ``cam_t_m2c`` (not re-centred).
        intersector: its :class:`~pppkit.sim.MeshIntersector` (built once, reused for every pose).
        center: ``(3,)`` centre of its bounding box; extents: ``(3,)`` its size. NOCS is
            ``(x - center) / extents + 0.5`` (pppkit's convention: the simulator's meshes are centred).
        sha256: digest of the mesh file (part of the records' keys).
    """

    obj_id: int
    mesh: trimesh.Trimesh
    intersector: MeshIntersector
    center: np.ndarray
    extents: np.ndarray
    sha256: str

    @classmethod
    def from_file(cls, obj_id: int, path: str | Path, unit: str = "mm") -> AnnotationModel:
        """Load ``path`` (any mesh trimesh reads) in ``unit`` (BOP: ``"mm"``), keeping its frame."""
        path = Path(path)
        if not path.is_file():
            raise MissingFileError(f"{path}: model mesh of object {obj_id} not found")
        mesh = trimesh.load(path, force="mesh")
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ValueError(f"{path}: no triangles found")
        mesh.apply_scale(metres_per_unit(unit))
        lo, hi = mesh.bounds
        if np.any(hi - lo <= 0):
            raise ValueError(f"{path}: the mesh is flat along an axis (extents {hi - lo}); NOCS needs a 3D box")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        return cls(int(obj_id), mesh, MeshIntersector(mesh), (lo + hi) / 2, hi - lo, digest)


def load_annotation_models(
    models_root: str | Path, obj_ids: Sequence[int], unit: str = "mm"
) -> dict[int, AnnotationModel]:
    """:class:`AnnotationModel` of each id from ``models_root/obj_{obj_id:06d}.{ply,obj,stl}``."""
    root = Path(models_root)
    out = {}
    for obj_id in sorted({int(i) for i in obj_ids}):
        paths = [root / f"obj_{obj_id:06d}{ext}" for ext in (".ply", ".obj", ".stl")]
        path = next((p for p in paths if p.is_file()), paths[0])
        out[obj_id] = AnnotationModel.from_file(obj_id, path, unit)
    return out


@dataclass
class InstanceMaps:
    """The maps of one annotated instance in one frame.

    Attributes:
        mask: ``(H, W)`` bool, the full silhouette; mask_visib: ``(H, W)`` bool, its visible part.
        normals: ``(3, H, W)`` float32 unit camera-frame normals facing the camera (0 outside ``mask_visib``).
        nocs: ``(3, H, W)`` float32 NOCS in [0, 1] (0 outside ``mask_visib``).
        info: the ``scene_gt_info`` entry: ``bbox_obj``, ``bbox_visib`` (xywh, -1s when empty),
            ``px_count_all``, ``px_count_valid`` (with a depth value), ``px_count_visib``, ``visib_fract``.
    """

    mask: np.ndarray
    mask_visib: np.ndarray
    normals: np.ndarray
    nocs: np.ndarray
    info: dict[str, Any]


def _camera(K: np.ndarray, image_size: tuple[int, int]) -> Camera:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or abs(K[0, 1]) > 1e-9 or np.any(K[2] != (0.0, 0.0, 1.0)) or abs(K[1, 0]) > 1e-9:
        raise ValueError(
            f"K must be a (3, 3) pinhole matrix without skew [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {K}"
        )
    H, W = (int(v) for v in image_size)
    return Camera(width=W, height=H, fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]))


def annotate_frame(
    models: Mapping[int, AnnotationModel],
    instances: Sequence[Mapping[str, Any]],
    K: np.ndarray,
    image_size: tuple[int, int],
    depth: np.ndarray | None = None,
    depth_tolerance: float = DEPTH_TOLERANCE,
) -> list[InstanceMaps]:
    """Render the maps of every annotated instance of one frame, with occlusion between them.

    Args:
        models: :class:`AnnotationModel` per obj_id.
        instances: ``[{"obj_id", "R" (3, 3), "t" (3,) metres}]`` (:func:`pppkit.io.load_scene_gt`):
            ``x_cam = R x_model + t``.
        K: ``(3, 3)`` intrinsics (OpenCV: pixel centres at integer coordinates).
        image_size: ``(H, W)``.
        depth: optional ``(H, W)`` measured depth ``z`` in metres (0: no measurement). A pixel of an
            instance stays visible where ``z_instance <= depth + depth_tolerance`` or depth is 0.
        depth_tolerance: metres (default: the BOP toolkit's 15 mm).

    Returns:
        One :class:`InstanceMaps` per instance, in order.

    Example:
        >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
        >>> model = AnnotationModel(1, box, MeshIntersector(box), np.zeros(3), np.full(3, 0.1), "")
        >>> K = np.array([[100.0, 0, 15.5], [0, 100.0, 15.5], [0, 0, 1]])
        >>> near = {"obj_id": 1, "R": np.eye(3), "t": np.array([0.0, 0.0, 0.5])}
        >>> far = {"obj_id": 1, "R": np.eye(3), "t": np.array([0.0, 0.0, 1.0])}
        >>> a, b = annotate_frame({1: model}, [near, far], K, (32, 32))
        >>> int(a.mask_visib.sum()), int(b.mask.sum()), int(b.mask_visib.sum())  # the far box is hidden
        (484, 100, 0)
    """
    camera = _camera(K, image_size)
    H, W = camera.height, camera.width
    if depth is not None and np.shape(depth) != (H, W):
        raise ValueError(f"depth must be (H, W) = {(H, W)}, got {np.shape(depth)}")
    for k, inst in enumerate(instances):
        if int(inst["obj_id"]) not in models:
            raise ValueError(f"instance {k}: no model for obj_id {inst['obj_id']} (models of {sorted(models)})")
    rays = pixel_rays(camera)
    bodies = [
        Body(models[int(i["obj_id"])].mesh, i["R"], i["t"], intersector=models[int(i["obj_id"])].intersector)
        for i in instances
    ]
    for k, body in enumerate(bodies):
        if not np.allclose(body.R.T @ body.R, np.eye(3), atol=1e-5) or np.linalg.det(body.R) < 0:
            raise ValueError(f"instance {k}: R is not a rotation (R^T R = I, det 1 within 1e-5): {body.R.tolist()}")
    hits = [cast_into_image(body, camera, rays) for body in bodies]
    _, label = nearest_surface(np.full(H * W, np.inf), hits)
    ray_z = rays.reshape(-1, 3)[:, 2]
    flat_depth = None if depth is None else np.asarray(depth, dtype=np.float64).reshape(-1)
    out = []
    for k, ((h, pix), inst) in enumerate(zip(hits, instances, strict=True)):
        model = models[int(inst["obj_id"])]
        sel = label[pix] == k + 1
        if flat_depth is not None:
            d = flat_depth[pix]
            sel &= (d <= 0) | (h.dist * ray_z[pix] <= d + depth_tolerance)
        vis = pix[sel]
        n = h.normals[sel]
        n[np.einsum("ij,ij->i", n, rays.reshape(-1, 3)[vis]) > 0] *= -1.0  # open meshes seen from inside
        normals = np.zeros((3, H * W), np.float32)
        normals[:, vis] = n.T
        nocs = np.zeros((3, H * W), np.float32)
        nocs[:, vis] = ((h.points_model[sel] - model.center) / model.extents + 0.5).T
        mask, mask_visib = np.zeros(H * W, bool), np.zeros(H * W, bool)
        mask[pix], mask_visib[vis] = True, True
        n_all, n_vis = len(pix), len(vis)
        n_valid = n_all if flat_depth is None else int((flat_depth[pix] > 0).sum())
        info = {
            "bbox_obj": pixel_box(pix, W).tolist(),
            "bbox_visib": pixel_box(vis, W).tolist(),
            "px_count_all": n_all,
            "px_count_valid": n_valid,
            "px_count_visib": n_vis,
            "visib_fract": float(n_vis / n_all) if n_all else 0.0,
        }
        out.append(
            InstanceMaps(
                mask.reshape(H, W), mask_visib.reshape(H, W), normals.reshape(3, H, W), nocs.reshape(3, H, W), info
            )
        )
    return out


def compare_maps(
    reference: Mapping[str, np.ndarray], rebuilt: Mapping[str, np.ndarray], band: int = 1
) -> dict[str, float]:
    """How well rebuilt maps reproduce reference ones (``mask_visib`` (H, W), ``normals``, ``nocs`` (3, H, W)).

    Args:
        reference / rebuilt: the two sets of maps.
        band: half-width in pixels of the boundary band around the reference mask's edge
            (pixels within ``band`` of a pixel of the other side) where masks may differ.

    Returns:
        ``iou`` of the masks; ``mismatch_outside_band`` / ``mismatch_in_band``: pixels that differ;
        ``band_width`` (= ``2 * band``); over the pixels in both masks, ``normal_median_deg`` /
        ``normal_p99_deg`` (angle between the normals) and ``nocs_median`` / ``nocs_p99`` (largest
        per-channel absolute difference).
    """
    a, b = np.asarray(reference["mask_visib"], bool), np.asarray(rebuilt["mask_visib"], bool)
    if a.shape != b.shape:
        raise ValueError(f"mask_visib shapes differ: {a.shape} and {b.shape}")
    union = (a | b).sum()
    kernel = np.ones((2 * band + 1, 2 * band + 1), np.uint8)
    a8 = a.astype(np.uint8)
    edge = (cv2.dilate(a8, kernel) > 0) & ~(cv2.erode(a8, kernel, borderValue=1) > 0)
    both = a & b
    na = np.asarray(reference["normals"], np.float64)[:, both]  # float64: arccos near 1 is coarse in float32
    nb = np.asarray(rebuilt["normals"], np.float64)[:, both]
    cos = np.clip((na * nb).sum(axis=0), -1.0, 1.0)
    angle = np.degrees(np.arccos(cos)) if cos.size else np.zeros(1)
    dn = np.abs(np.asarray(reference["nocs"])[:, both] - np.asarray(rebuilt["nocs"])[:, both])
    dn = dn.max(axis=0) if dn.size else np.zeros(1)
    return {
        "iou": float(both.sum() / union) if union else 1.0,
        "mismatch_outside_band": int(((a != b) & ~edge).sum()),
        "mismatch_in_band": int(((a != b) & edge).sum()),
        "band_width": 2 * band,
        "normal_median_deg": float(np.median(angle)),
        "normal_p99_deg": float(np.percentile(angle, 99)),
        "nocs_median": float(np.median(dn)),
        "nocs_p99": float(np.percentile(dn, 99)),
    }


# ---------------------------------------------------------------- datasets on disk


def _scene_folders(root: Path, layout: str) -> list[Path]:
    pattern = "*/scene_gt.json" if layout == "pppkit" else "*/*/scene_gt.json"
    return sorted(p.parent for p in root.glob(pattern) if p.parent.name != "models")


def _image_size(scene: Path, im_id: int) -> tuple[int, int]:
    """``(H, W)`` of a frame, from the PNG header of its first polarised image (or ``rgb/``, ``gray/``)."""
    for path in (
        scene / POL_DIR / f"{im_id:06d}_{ANGLE_SUFFIXES[0]}.png",
        scene / "rgb" / f"{im_id:06d}.png",
        scene / "gray" / f"{im_id:06d}.png",
    ):
        if path.is_file():
            with path.open("rb") as f:
                head = f.read(24)
            if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":  # width, height: big-endian
                width, height = struct.unpack(">II", head[16:24])
                return int(height), int(width)
            return read_image(path).shape[:2]
    raise MissingFileError(
        f"{scene}: no image of frame {im_id} (pol/{im_id:06d}_0.png, rgb/ or gray/) to take the image size from"
    )


def _map_names(im_id: int, count: int, per_instance: bool) -> list[str]:
    """File names of a frame's instances: per frame (``{im_id}.png``) for one instance in the PPP-Net layout, else BOP's."""
    if count == 1 and not per_instance:
        return [f"{im_id:06d}.png"]
    return [f"{im_id:06d}_{k:06d}.png" for k in range(count)]


def _record_key(
    instances: Sequence[Mapping[str, Any]],
    K: np.ndarray,
    models: Mapping[int, AnnotationModel],
    settings: Mapping[str, Any],
) -> str:
    data = {
        "version": _VERSION,
        "instances": [
            {"obj_id": int(i["obj_id"]), "R": np.asarray(i["R"]).tolist(), "t": np.asarray(i["t"]).tolist()}
            for i in instances
        ],
        "K": np.asarray(K).tolist(),
        "meshes": {str(i["obj_id"]): models[int(i["obj_id"])].sha256 for i in instances},
        **settings,
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _read_record(scene: Path, im_id: int) -> dict[str, Any] | None:
    path = scene / ANNOTATE_DIR / f"{im_id:06d}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _write_maps(scene: Path, name: str, maps: InstanceMaps) -> None:
    write_png(scene / MASK_DIR / name, maps.mask.astype(np.uint8) * 255)
    write_png(scene / MASK_VISIB_DIR / name, maps.mask_visib.astype(np.uint8) * 255)
    write_png(scene / NORMALS_DIR / name, encode_normals(maps.normals, maps.mask_visib, bgr=True))
    write_png(scene / NOCS_DIR / name, encode_nocs(maps.nocs, maps.mask_visib, bgr=True))


def _read_depth(scene: Path, im_id: int, depth_scale: float) -> np.ndarray:
    path = scene / DEPTH_DIR / f"{im_id:06d}.png"
    if not path.is_file():
        raise MissingFileError(f"{path}: depth map not found (use_depth=true needs depth/ for every frame)")
    raw = read_image(path)
    if raw.ndim != 2:
        raise ValueError(f"{path}: a depth map has one channel, got shape {raw.shape}")
    return raw.astype(np.float64) * depth_scale / 1000.0


def annotate_dataset(
    root: str | Path,
    layout: str = "pppkit",
    *,
    scenes: Sequence[str] | None = None,
    models_root: str | Path | None = None,
    use_depth: bool = False,
    depth_tolerance: float = DEPTH_TOLERANCE,
    overwrite: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Write the maps and ``scene_gt_info.json`` of every frame of a dataset from its meshes and poses (resumable).

    Frames whose record holds the same key (poses, ``K``, mesh files, settings) are skipped;
    ``scene_gt_info.json`` is written afresh from the records at the end of every run.

    Args:
        root: the dataset. ``layout="pppkit"``: one folder per object (``root/<name>/``,
            ``scene_gt.json`` in metres); ``layout="bop"``: ``root/<split>/<scene_id:06d>/``
            (``scene_gt.json`` in mm). Either way ``scene_camera.json`` per folder and the meshes
            in ``root/models/`` (mm, BOP's ``obj_{obj_id:06d}.ply``).
        layout: ``"pppkit"`` or ``"bop"``. File names: ``{im_id:06d}.png`` for a single-instance
            frame of the PPP-Net layout, ``{im_id:06d}_{gt_id:06d}.png`` otherwise (BOP's).
        scenes: scene folders relative to ``root`` (default: every folder with ``scene_gt.json``).
        models_root: meshes folder (default ``root/models``).
        use_depth: mask out what is in front of the annotated surfaces in ``depth/{im_id:06d}.png``
            (``depth_scale`` of ``scene_camera.json``; 0 = no measurement).
        depth_tolerance: metres of the depth test.
        overwrite: replace map files this function has no record of (else it raises, naming them).
        progress: tqdm bar.

    Returns:
        ``{"root", "scenes", "annotated", "skipped", "instances"}``.

    Raises:
        FileExistsError: map files it did not write would be overwritten and not ``overwrite``.
    """
    root = Path(root)
    if layout not in ("pppkit", "bop"):
        raise ValueError(f"layout must be 'pppkit' or 'bop', got {layout!r}")
    if depth_tolerance < 0:
        raise ValueError(f"depth_tolerance must be >= 0 metres, got {depth_tolerance}")
    folders = [root / s for s in scenes] if scenes is not None else _scene_folders(root, layout)
    if not folders:
        raise MissingFileError(f"{root}: no scene folders with scene_gt.json for layout={layout!r}")
    unit = "m" if layout == "pppkit" else "mm"
    settings = {"use_depth": bool(use_depth), "depth_tolerance": float(depth_tolerance) if use_depth else None}
    plans = []  # (scene, gt, cams) per folder
    for scene in folders:
        gt = load_scene_gt(scene / "scene_gt.json", unit=unit)
        cams = load_scene_camera(scene / "scene_camera.json")
        missing = sorted(set(gt) - set(cams))
        if missing:
            raise ValueError(f"{scene / 'scene_camera.json'}: no camera for images {missing[:10]}")
        plans.append((scene, gt, cams))
    obj_ids = {int(i["obj_id"]) for _, gt, _ in plans for objs in gt.values() for i in objs}
    models = load_annotation_models(models_root or root / "models", obj_ids)
    todo, conflicts, skipped = [], [], 0
    for scene, gt, cams in plans:
        for im_id, instances in sorted(gt.items()):
            key = _record_key(instances, cams[im_id]["K"], models, settings)
            record = _read_record(scene, im_id)
            if record is not None and record.get("state") == "done" and record.get("key") == key:
                skipped += 1
                continue
            names = _map_names(im_id, len(instances), layout == "bop")
            ours = set(record["files"]) if record is not None else set()
            conflicts += [
                scene / d / n for d in _MAP_DIRS for n in names if (scene / d / n).is_file() and f"{d}/{n}" not in ours
            ]
            todo.append((scene, im_id, instances, cams[im_id], key, names))
    if conflicts and not overwrite:
        listed = ", ".join(str(p) for p in conflicts[:5])
        raise FileExistsError(
            f"{len(conflicts)} map files were not written by pppkit-annotate and would be overwritten "
            f"(e.g. {listed}). Delete them, or replace them: overwrite=True here, overwrite=true on the command line."
        )
    for scene, *_ in plans:
        for sub in (*_MAP_DIRS, ANNOTATE_DIR):
            (scene / sub).mkdir(parents=True, exist_ok=True)
    for scene, im_id, instances, cam, key, names in tqdm(todo, desc="annotate", unit="frame", disable=not progress):
        depth = _read_depth(scene, im_id, float(cam.get("depth_scale", 1.0))) if use_depth else None
        maps = annotate_frame(models, instances, cam["K"], _image_size(scene, im_id), depth, depth_tolerance)
        files = [f"{d}/{n}" for n in names for d in _MAP_DIRS]
        record_path = scene / ANNOTATE_DIR / f"{im_id:06d}.json"
        # the files are claimed before they are written: a killed run leaves them ours to replace
        write_json_atomic(record_path, {"state": "writing", "key": key, "files": files})
        for name, m in zip(names, maps, strict=True):
            _write_maps(scene, name, m)
        write_json_atomic(record_path, {"state": "done", "key": key, "files": files, "info": [m.info for m in maps]})
    instances_total = 0
    for scene, gt, _cams in plans:
        infos = {im_id: _read_record(scene, im_id)["info"] for im_id in sorted(gt)}
        instances_total += sum(len(v) for v in infos.values())
        with atomic_path(scene / "scene_gt_info.json") as tmp:
            save_scene_gt_info(tmp, infos)
    return {
        "root": str(root),
        "scenes": [str(s.relative_to(root)) for s, _, _ in plans],
        "annotated": len(todo),
        "skipped": skipped,
        "instances": instances_total,
    }
