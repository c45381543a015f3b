"""Dataset writer: renders simulated frames into the on-disk layout (resumable, atomic per frame, parallel).

Every file of a frame is written to a temporary name and renamed (atomic), the record last, so
an interrupted run (even a killed one) leaves no half-written frame and a re-run renders only what
is missing: it writes a killed frame's temporary names again and renames them, so the result is
byte-identical to an uninterrupted render.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from pppkit.io import (
    load_models_info,
    save_models_info,
    save_scene_camera,
    save_scene_gt,
    save_scene_gt_info,
)
from pppkit.io.atomic import atomic_path, remove_stale_temporaries
from pppkit.sim import Camera, Frame, ObjectModel, SceneConfig, get_object, render_frame, resolve_objects

from .fingerprint import (
    FINGERPRINT_FILE,
    DatasetMismatchError,
    fingerprint_diff,
    fingerprint_hash,
    load_fingerprint,
    render_fingerprint,
)
from .layout import (
    _PNG_NOISY,
    ANGLE_SUFFIXES,
    DEPTH_DIR,
    DEPTH_SCALE,
    FRAME_DIRS,
    MASK_DIR,
    MASK_VISIB_DIR,
    NOCS_DIR,
    NORMALS_DIR,
    POL_DIR,
    RECORDS_DIR,
    _quantise_hwc,
    encode_nocs,
    encode_normals,
    write_json_atomic,
    write_png,
)
from .splits import extra_train_ids, load_split, make_split

__all__ = ["write_dataset", "write_frame"]

_WORKER: dict[str, Any] = {}  # the render settings of this (worker) process


def write_frame(folder: str | Path, im_id: int, frame: Frame, *, write_depth: bool = True) -> dict[str, Any]:
    """Write one frame's images into an object folder; return its record (GT, camera, info).

    The record is not written here (see :func:`write_dataset`, which writes it last). The maps
    written are the target's; a frame's companions (``SceneConfig.companions``) are listed in the
    record only, as further ``scene_gt`` instances (their maps: :func:`~pppkit.data.annotate_dataset`).
    """
    folder = Path(folder)
    bits = frame.bits or 16
    levels = 2**bits - 1
    dtype = np.uint8 if bits == 8 else np.uint16
    for k, suffix in enumerate(ANGLE_SUFFIXES):
        img = _quantise_hwc(frame.quad[k], levels, 0.0, levels, dtype, bgr=True)
        write_png(folder / POL_DIR / f"{im_id:06d}_{suffix}.png", img, _PNG_NOISY)
    write_png(folder / MASK_DIR / f"{im_id:06d}.png", frame.mask.astype(np.uint8) * 255)
    write_png(
        folder / MASK_VISIB_DIR / f"{im_id:06d}.png",
        frame.mask_visib.astype(np.uint8) * 255,
    )
    write_png(
        folder / NORMALS_DIR / f"{im_id:06d}.png",
        encode_normals(frame.normals, frame.mask_visib, bgr=True),
    )
    write_png(
        folder / NOCS_DIR / f"{im_id:06d}.png",
        encode_nocs(frame.nocs, frame.mask_visib, bgr=True),
    )
    if write_depth:
        depth = np.round(frame.depth * 1000.0 / DEPTH_SCALE)
        write_png(
            folder / DEPTH_DIR / f"{im_id:06d}.png",
            np.clip(depth, 0, 65535).astype(np.uint16),
        )
    record: dict[str, Any] = {
        "scene_gt": {
            "obj_id": int(frame.obj_id),
            "R": frame.R.reshape(-1).tolist(),
            "t": frame.t.tolist(),
        },
        "scene_camera": {
            "K": frame.K.reshape(-1).tolist(),
            "depth_scale": DEPTH_SCALE,
            "bits": int(bits),
        },
        "scene_gt_info": {
            "bbox_obj": [int(v) for v in frame.bbox_obj],
            "bbox_visib": [int(v) for v in frame.bbox_visib],
            "px_count_all": int(frame.px_count_all),
            "px_count_visib": int(frame.px_count_visib),
            "px_count_valid": int(frame.px_count_all),
            "visib_fract": float(frame.visib_fract),
        },
    }
    if frame.companions:  # further instances of scene_gt; their maps and info come from pppkit-annotate
        record["companions"] = [
            {"obj_id": int(c["obj_id"]), "R": c["R"].reshape(-1).tolist(), "t": c["t"].tolist()}
            for c in frame.companions
        ]
    return record


def _init_worker(
    objects: list[ObjectModel],
    camera: Camera,
    config: SceneConfig,
    seed: int,
    root: str,
    write_depth: bool,
) -> None:
    _WORKER.update(
        objects=objects,
        camera=camera,
        config=config,
        seed=seed,
        root=root,
        write_depth=write_depth,
    )


def _init_pool_worker(*args: Any) -> None:
    """Worker-process initialiser: one torch thread per process (the processes fill the cores)."""
    import torch

    torch.set_num_threads(1)
    _init_worker(*args)


def _render_task(task: tuple[int, int]) -> tuple[int, int]:
    k, im_id = task
    w = _WORKER
    obj = w["objects"][k]
    folder = Path(w["root"]) / obj.name
    frame = render_frame(obj, seed=(w["seed"], obj.obj_id, im_id), camera=w["camera"], config=w["config"])
    record = write_frame(folder, im_id, frame, write_depth=w["write_depth"])
    write_json_atomic(folder / RECORDS_DIR / f"{im_id:06d}.json", record)
    return k, im_id


def _frame_done(folder: Path, im_id: int) -> bool:
    if not (folder / RECORDS_DIR / f"{im_id:06d}.json").is_file():
        return False
    names = [f"pol/{im_id:06d}_{s}.png" for s in ANGLE_SUFFIXES]
    names += [f"{d}/{im_id:06d}.png" for d in (MASK_VISIB_DIR, NORMALS_DIR, NOCS_DIR)]
    return all((folder / n).is_file() for n in names)


def _finalise_folder(folder: Path, im_ids: Sequence[int]) -> None:
    """Merge the per-frame records of ``im_ids`` into scene_gt / scene_camera / scene_gt_info (atomically)."""
    gt, cam, info = {}, {}, {}
    for im_id in im_ids:
        rec = json.loads((folder / RECORDS_DIR / f"{im_id:06d}.json").read_text())
        gt[im_id] = [
            {"obj_id": g["obj_id"], "R": np.asarray(g["R"]).reshape(3, 3), "t": np.asarray(g["t"])}
            for g in [rec["scene_gt"], *rec.get("companions", [])]
        ]
        c = dict(rec["scene_camera"])
        c["K"] = np.asarray(c["K"]).reshape(3, 3)
        cam[im_id] = c
        info[im_id] = [rec["scene_gt_info"]]
    for name, saver, data in (
        ("scene_gt.json", lambda p, d: save_scene_gt(p, d, unit="m"), gt),
        ("scene_camera.json", save_scene_camera, cam),
        ("scene_gt_info.json", save_scene_gt_info, info),
    ):
        with atomic_path(folder / name) as tmp:
            saver(tmp, data)


def _write_models(root: Path, objects: list[ObjectModel]) -> None:
    models = root / "models"
    models.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(models)
    # keep the entries of objects rendered into this root by earlier calls
    existing = models / "models_info.json"
    infos = dict(load_models_info(existing)) if existing.is_file() else {}
    for obj in objects:
        path = models / f"obj_{obj.obj_id:06d}.ply"
        if not path.is_file():
            mesh_mm = obj.mesh.copy()
            mesh_mm.apply_scale(1000.0)
            with atomic_path(path, ".tmp.ply") as tmp:
                mesh_mm.export(tmp)
        m = obj.material
        material = {f.name: getattr(m, f.name) for f in fields(m)}
        ior = m.render_ior
        material["ior"] = [ior.real, ior.imag]
        infos[obj.obj_id] = {
            **obj.info,
            "name": obj.name,
            "eta": obj.eta,
            "interfaces": obj.interfaces,
            "material": material,
        }
    with atomic_path(models / "models_info.json") as tmp:
        save_models_info(tmp, infos)


def _rendered_parts(root: Path) -> list[Path]:
    """What a render wrote into ``root``: fingerprint, split, models/ and the object folders (those with ``.frames/``)."""
    if not root.is_dir():
        return []
    parts = [root / name for name in (FINGERPRINT_FILE, "split.json", "models") if (root / name).exists()]
    return parts + sorted(p for p in root.iterdir() if (p / RECORDS_DIR).is_dir())


def _value_at(fingerprint: Mapping[str, Any], key: str) -> str:
    value: Any = fingerprint
    for part in key.split("."):
        value = value.get(part, "(absent)") if isinstance(value, Mapping) else "(absent)"
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _claim_root(root: Path, fingerprint: dict[str, Any], overwrite: bool) -> None:
    """Check ``root`` against the render's fingerprint, clear it when ``overwrite`` and it differs, then store it.

    An empty root, or one rendered with the same settings, is kept (its objects' entries merged).
    A root rendered with other settings, or holding a render without a fingerprint (pppkit before
    fingerprints), raises :class:`DatasetMismatchError`, unless ``overwrite``: then everything a
    render wrote there (:func:`_rendered_parts`) is deleted first.
    """
    stored = load_fingerprint(root)
    ways_out = (
        "Render into another folder (pppkit-render: another data.name=...; write_dataset: another root), "
        "or replace this dataset (data.overwrite=true; write_dataset(..., overwrite=True)): its render is "
        "deleted and rendered afresh."
    )
    problem = None
    if stored is None and _rendered_parts(root):
        problem = (
            f"{root}: holds a rendered dataset without {FINGERPRINT_FILE} (written by a pppkit without "
            f"fingerprints): what rendered it cannot be checked. Read it as it is with data=layout "
            f"data.root={root}. {ways_out}"
        )
    keys = fingerprint_diff(stored, fingerprint) if stored is not None else []
    if keys:
        changes = ", ".join(f"{k}: {_value_at(stored, k)} -> {_value_at(fingerprint, k)}" for k in keys[:8])
        more = f" (and {len(keys) - 8} more)" if len(keys) > 8 else ""
        problem = (
            f"{root}: this dataset was rendered with other settings; the keys that differ "
            f"(stored -> asked): {changes}{more}. {ways_out}"
        )
    if problem is not None:
        if not overwrite:
            raise DatasetMismatchError(problem)
        for part in _rendered_parts(root):
            if part.is_dir():
                shutil.rmtree(part)
            else:
                part.unlink()
        stored = None
    merged = dict(fingerprint)
    if stored is not None:
        merged["objects"] = {**stored.get("objects", {}), **fingerprint["objects"]}
    root.mkdir(parents=True, exist_ok=True)
    write_json_atomic(root / FINGERPRINT_FILE, {"hash": fingerprint_hash(merged), "fingerprint": merged}, indent=1)


def write_dataset(
    root: str | Path,
    objects: Sequence[str | ObjectModel | Mapping[str, Any]] | str | None = None,
    num_frames: int = 100,
    seed: int = 0,
    workers: int = 0,
    train_fraction: float = 0.1,
    *,
    val_fraction: float = 0.1,
    extra_train_frames: int = 0,
    camera: Camera | Mapping[str, Any] | None = None,
    config: SceneConfig | Mapping[str, Any] | None = None,
    write_depth: bool = True,
    overwrite: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Render a simulated dataset in the PPP-Net layout (resumable, atomic per frame, parallel).

    Frame ``im_id`` of object ``obj`` uses the seed ``(seed, obj.obj_id, im_id)``, so the content
    does not depend on ``workers`` nor on interruptions: a re-run skips completed frames and
    re-renders incomplete ones identically. The split file (:func:`make_split`) holds about
    ``train_fraction`` of each object's frames for training (paper: 10 %), ``val_fraction`` of those
    moved to ``"val"`` for model selection, and the rest for testing; a frame's split depends only
    on ``(seed, object name, im_id)``, so rendering more frames later only adds frames. Objects
    rendered into ``root`` by earlier calls keep their splits.

    ``extra_train_frames`` renders that many more frames per object that only ever train, with ids
    from :data:`~pppkit.data.splits.EXTRA_TRAIN_START` on (seeded like every frame), listed in
    ``split.json``'s ``"extra_train"``: a larger training set whose test and validation frames
    are those of the base frames. They are not part of ``"train"``: a reader picks how many it
    trains on (``PolarDataModule(extra_train_frames=...)``,
    :func:`~pppkit.data.splits.with_extra_train`), so one dataset serves both data regimes, and
    a later call asking for fewer (or none) keeps the ones on disk listed.

    ``root/fingerprint.json`` records what rendered the dataset (:mod:`pppkit.data.fingerprint`:
    renderer version, camera, scene config, seed, split fractions, depth, each object's mesh and
    material). A later call with other settings for an object the root holds raises
    :class:`~pppkit.data.fingerprint.DatasetMismatchError` naming the keys that differ, and so
    does a root rendered without a fingerprint; ``overwrite=True`` deletes that render first and
    renders afresh.

    Args:
        root: output folder.
        objects: zoo names, :class:`ObjectModel` or mesh config mappings (default: all six).
        num_frames: frames per object.
        seed: global seed.
        workers: worker processes (0 = in this process).
        train_fraction: training fraction per object (validation frames included; paper: 0.1).
        val_fraction: fraction of the training frames held out for validation, in ``[0, 1)``.
        extra_train_frames: frames per object rendered beyond ``num_frames`` for training only.
        camera: :class:`Camera` or a mapping of its fields (default: the paper's camera).
        config: :class:`SceneConfig` or a mapping of its fields (bits, noise, clutter, ...).
        write_depth: also write ``depth/`` (BOP 16-bit depth).
        overwrite: replace a render of ``root`` made with other settings (or without a fingerprint)
            instead of raising; a render with the same settings is kept either way.
        progress: show a tqdm progress bar.

    Returns:
        Summary ``{"root", "rendered", "skipped", "objects", "num_frames", "extra_train_frames"}``.

    Raises:
        DatasetMismatchError: ``root`` holds a render with other settings (or an unchecked one) and not ``overwrite``.

    Example:
        >>> import tempfile
        >>> from pppkit.sim import DEFAULT_CAMERA
        >>> out = write_dataset(tempfile.mkdtemp(), ["can"], num_frames=2, camera=DEFAULT_CAMERA.scaled(0.1), progress=False)
        >>> out["rendered"], out["skipped"]
        (2, 0)
    """
    root = Path(root)
    if num_frames < 0:
        raise ValueError(f"num_frames must be >= 0, got {num_frames}")
    if workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}")
    make_split(num_frames, train_fraction, seed, "", val_fraction)  # check the arguments before rendering
    extra_train_ids(extra_train_frames)
    camera = Camera.from_any(camera)
    config = SceneConfig.from_any(config)
    objs = resolve_objects(objects)
    _claim_root(
        root, render_fingerprint(objs, camera, config, seed, train_fraction, val_fraction, write_depth), overwrite
    )
    remove_stale_temporaries(root)
    names = {o.name for o in objs}
    _write_models(root, objs + [get_object(n) for n in dict.fromkeys(config.companions) if n not in names])
    stored_split = load_split(root) if (root / "split.json").is_file() else {}
    stored_extra = stored_split.get("extra_train", {})
    todo, skipped = [], 0
    # extra frames an earlier call rendered stay listed: a call for fewer must not hide them from another regime
    extra = {o.name: extra_train_ids(max(int(extra_train_frames), len(stored_extra.get(o.name, [])))) for o in objs}
    for k, obj in enumerate(objs):
        folder = root / obj.name
        for sub in FRAME_DIRS:
            (folder / sub).mkdir(parents=True, exist_ok=True)
            remove_stale_temporaries(folder / sub)  # of a render killed mid-write
        remove_stale_temporaries(folder)
        for im_id in [*range(num_frames), *extra[obj.name]]:
            if _frame_done(folder, im_id):
                skipped += 1
            else:
                todo.append((k, im_id))
    # nothing to render (a finished dataset): no empty "render: 0frame" bar
    bar = tqdm(total=len(todo), desc="render", unit="frame", disable=not progress or not todo)
    init = (objs, camera, config, seed, str(root), write_depth)
    if workers == 0 or len(todo) <= 1:
        _init_worker(*init)
        for task in todo:
            _render_task(task)
            bar.update()
    else:
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
        with ctx.Pool(workers, initializer=_init_pool_worker, initargs=init) as pool:
            for _ in pool.imap_unordered(_render_task, todo, chunksize=1):
                bar.update()
    bar.close()
    # keep the splits of objects rendered by earlier calls
    split_data: dict[str, Any] = {"train": {}, "val": {}, "test": {}, "extra_train": {}, **stored_split}
    split_data.update(train_fraction=train_fraction, val_fraction=val_fraction, seed=seed)
    for obj in objs:
        _finalise_folder(root / obj.name, [*range(num_frames), *extra[obj.name]])
        for key, ids in make_split(num_frames, train_fraction, seed, obj.name, val_fraction).items():
            split_data[key][obj.name] = ids
        split_data["extra_train"][obj.name] = extra[obj.name]
    if not any(split_data["extra_train"].values()):  # a dataset without extra frames keeps its split.json as it was
        del split_data["extra_train"]
    write_json_atomic(root / "split.json", split_data)
    return {
        "root": str(root),
        "rendered": len(todo),
        "skipped": skipped,
        "objects": [o.name for o in objs],
        "num_frames": num_frames,
        "extra_train_frames": int(extra_train_frames),
    }
