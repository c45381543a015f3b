"""Train / validation / test splits of a dataset: a frame's split depends only on (seed, object, frame id).

Two id ranges: the base frames ``0 .. num_frames - 1`` are split by a hash of each frame
(:func:`make_split`); the extra training frames, from :data:`EXTRA_TRAIN_START` on, are training
frames only (``split.json``'s ``"extra_train"``). A larger training set is the base dataset plus
extra frames (:func:`with_extra_train`): its test and validation frames are those of the base
dataset, so results of the two data regimes are scored on the same frames.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pppkit._errors import MissingFileError
from pppkit.io._json import read_json

from .sampling import seed_from

__all__ = [
    "EXTRA_TRAIN_START",
    "extra_train_ids",
    "frame_uniform",
    "load_split",
    "make_split",
    "split_validation",
    "with_extra_train",
    "with_validation",
]

#: Image id of the first extra training frame: base frames have smaller ids, so the two never meet.
EXTRA_TRAIN_START = 100_000


def extra_train_ids(count: int) -> list[int]:
    """Image ids of the first ``count`` extra training frames (:data:`EXTRA_TRAIN_START` on).

    Example:
        >>> extra_train_ids(3)
        [100000, 100001, 100002]
    """
    if count < 0:
        raise ValueError(f"extra_train_frames must be >= 0, got {count}")
    return list(range(EXTRA_TRAIN_START, EXTRA_TRAIN_START + int(count)))


def frame_uniform(seed: int, obj: str, im_id: int, stream: int = 0) -> float:
    """A uniform number in ``[0, 1)`` that depends only on ``(seed, obj, im_id, stream)`` (a hash, not a draw).

    The split rule of :func:`make_split`: a frame's split follows from its own number, so adding
    frames to a dataset never moves the frames it already had. ``obj`` is the object's name
    (CRC-32, stable across processes and platforms); ``stream`` separates independent rules
    (0: train/test, 1: validation).

    Example:
        >>> u = frame_uniform(0, "cup", 7)
        >>> 0.0 <= u < 1.0, u == frame_uniform(0, "cup", 7) != frame_uniform(0, "cup", 8)
        (True, True)
    """
    return seed_from(seed, zlib.crc32(str(obj).encode()), im_id, stream) / 2.0**63


def _pick(ids: Sequence[int], fraction: float, seed: int, obj: str, stream: int, at_least_one: bool) -> list[int]:
    """The ids whose :func:`frame_uniform` is below ``fraction``; the lowest one when none is and ``at_least_one``."""
    u = {int(i): frame_uniform(seed, obj, int(i), stream) for i in ids}
    picked = [i for i, v in u.items() if v < fraction]
    if not picked and at_least_one and u:
        picked = [min(u, key=u.__getitem__)]
    return sorted(picked)


def split_validation(train_ids: Sequence[int], val_fraction: float, seed: int, obj: str) -> tuple[list[int], list[int]]:
    """Split training frames into the frames to fit and the validation frames (the hash rule of :func:`make_split`).

    A frame is a validation frame when ``frame_uniform(seed, obj, im_id, 1) < val_fraction``; with
    more than one training frame at least one is chosen (the lowest number) and at least one stays
    for fitting. Used for datasets whose ``split.json`` has no ``"val"`` (real data).

    Args:
        train_ids: the object's training frame ids.
        val_fraction: expected fraction of them for validation, in ``[0, 1)``.
        seed: split seed; obj: object name.

    Returns:
        ``(fit, val)``: sorted, disjoint, together ``train_ids``.

    Example:
        >>> fit, val = split_validation(range(10), 0.2, seed=0, obj="cup")
        >>> sorted(fit + val) == list(range(10)), len(val) >= 1
        (True, True)
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    ids = sorted({int(i) for i in train_ids})
    val = _pick(ids, val_fraction, seed, obj, 1, at_least_one=val_fraction > 0 and len(ids) > 1)
    if len(val) == len(ids) > 1:  # keep a frame to fit: the one least inclined to validation
        val.remove(max(val, key=lambda i: frame_uniform(seed, obj, i, 1)))
    chosen = set(val)
    return [i for i in ids if i not in chosen], val


def make_split(
    num_frames: int, train_fraction: float, seed: int, obj: str, val_fraction: float = 0.0
) -> dict[str, list[int]]:
    """Train / validation / test ids of ``range(num_frames)``; each frame's split depends only on ``(seed, obj, im_id)``.

    A frame is a training frame when ``frame_uniform(seed, obj, im_id) < train_fraction`` (at
    least one when the fraction is > 0: the lowest number), else a test frame; the validation
    frames are then taken out of the training frames by :func:`split_validation`. Growing
    ``num_frames`` only adds frames: every earlier frame keeps its split (once the rule picks a
    frame by itself; the at-least-one fallback of a tiny dataset can move).

    Args:
        num_frames: frames of the object (ids ``0 .. num_frames - 1``).
        train_fraction: expected fraction of training frames (validation included), in ``[0, 1]``.
        seed: split seed.
        obj: object name.
        val_fraction: expected fraction of the training frames held out for validation, in ``[0, 1)``.

    Returns:
        ``{"train": fit ids, "val": validation ids, "test": test ids}``: sorted, disjoint, together
        ``range(num_frames)``.

    Example:
        >>> s = make_split(20, 0.5, seed=0, obj="cup", val_fraction=0.2)
        >>> sorted(s["train"] + s["val"] + s["test"]) == list(range(20)), len(s["val"]) >= 1
        (True, True)
        >>> set(make_split(30, 0.5, 0, "cup", 0.2)["test"]) >= set(s["test"])  # growing only adds
        True
    """
    if not 0 <= num_frames <= EXTRA_TRAIN_START:
        raise ValueError(
            f"num_frames must be in [0, {EXTRA_TRAIN_START}] (ids from {EXTRA_TRAIN_START} on are extra "
            f"training frames), got {num_frames}"
        )
    if not 0.0 <= train_fraction <= 1.0:
        raise ValueError(f"split (train fraction) must be in [0, 1], got {train_fraction}")
    ids = range(int(num_frames))
    train = _pick(ids, train_fraction, seed, obj, 0, at_least_one=train_fraction > 0)
    fit, val = split_validation(train, val_fraction, seed, obj)
    chosen = set(train)
    return {"train": fit, "val": val, "test": [i for i in ids if i not in chosen]}


def with_validation(split: Mapping[str, Any], val_fraction: float) -> dict[str, Any]:
    """``split`` (of :func:`load_split`) with a ``"val"`` split: as it is when it has one, else taken from ``"train"``.

    For each object without ``"val"`` ids (real data, or a split written before validation
    splits), its validation frames are drawn from its training frames by :func:`split_validation`
    with the split's ``"seed"`` (0 when absent) and removed from ``"train"``; the test split is
    never touched. The input is not modified.

    Example:
        >>> s = with_validation({"train": {"cup": list(range(10))}, "test": {"cup": [10, 11]}}, 0.2)
        >>> sorted(s["train"]["cup"] + s["val"]["cup"]) == list(range(10)), s["test"]["cup"]
        (True, [10, 11])
    """
    seed = int(split.get("seed", 0))
    train, val = dict(split["train"]), dict(split.get("val", {}))
    for name in set(train) - set(val):
        train[name], val[name] = split_validation(train[name], val_fraction, seed, name)
    return {**split, "train": train, "val": val}


def with_extra_train(split: Mapping[str, Any], count: int, objects: Sequence[str] | None = None) -> dict[str, Any]:
    """``split`` (of :func:`load_split`) with each object's first ``count`` extra frames added to ``"train"``.

    The extra training frames (``split.json``'s ``"extra_train"``, written by
    :func:`~pppkit.data.write_dataset` with ``extra_train_frames``) only ever train: the
    validation and test splits stay those of the base frames. ``objects`` names the objects that
    get them (None: every object of the split); the others keep their base frames, and a
    dataset's other objects need not have that many rendered. The input is not modified.

    Raises:
        ValueError: an object that gets extra frames has fewer than ``count`` on disk (render them).

    Example:
        >>> s = {"train": {"cup": [1, 4]}, "test": {"cup": [0, 2, 3]}, "extra_train": {"cup": [100000, 100001]}}
        >>> with_extra_train(s, 1)["train"], with_extra_train(s, 1)["test"]
        ({'cup': [1, 4, 100000]}, {'cup': [0, 2, 3]})
    """
    wanted = extra_train_ids(count)
    if not wanted:
        return dict(split)
    extra = split.get("extra_train", {})
    train = dict(split["train"])
    for name, ids in train.items():
        if objects is not None and name not in objects:
            continue
        have = set(extra.get(name, []))
        if not have.issuperset(wanted):
            raise ValueError(
                f"extra_train_frames={count}: object {name!r} has {len(have)} extra training frames on disk; "
                f"render them first (data.render.extra_train_frames={count}, or "
                f"write_dataset(..., extra_train_frames={count}))"
            )
        train[name] = sorted(set(ids) | set(wanted))
    return {**split, "train": train}


def load_split(root: str | Path) -> dict[str, Any]:
    """Read ``root/split.json`` -> ``{"train": {name: ids}, "test": {name: ids}}`` (+ ``"val"``, ``"extra_train"`` and the split's ``"seed"``, ... when written).

    ``"val"`` is optional (real data has none; :func:`with_validation` derives it from ``"train"``),
    and so is ``"extra_train"`` (:func:`with_extra_train`).
    """
    path = Path(root) / "split.json"
    if not path.is_file():
        raise MissingFileError(
            f"{path}: split file not found: {path.parent} is not a dataset in the PPP-Net layout, or one without "
            "split.json (pppkit-render and write_dataset write it; PolarPoseDataset(..., split='all') reads every frame)"
        )
    data = read_json(path)
    for key in ("train", "test", "val", "extra_train"):
        if (key in ("train", "test") or key in data) and not isinstance(data.get(key), dict):
            raise ValueError(f"{path}: missing key {key!r} (a mapping object name -> image ids)")
    return data
