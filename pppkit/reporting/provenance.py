"""What a model was trained on and what an evaluation evaluates: data records, object checks, the printed line.

A checkpoint written by ``pppkit-train`` carries, in ``hyper_parameters["data"]``, the training
data config (root made absolute) and the dataset's fingerprint (:mod:`pppkit.data.fingerprint`)
over the trained objects: plain data, so ``torch.load(weights_only=True)`` reads it. An
evaluation describes its data (dataset path, objects, split, ROI count, fingerprint and whether
it is the training data's), refuses data of objects the model does not know, and prints that
description before it starts.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, open_dict

from pppkit.config import plain
from pppkit.data.fingerprint import fingerprint_diff, fingerprint_hash, load_fingerprint, select_objects

__all__ = [
    "check_known_objects",
    "data_record",
    "dataset_fingerprint",
    "describe_evaluation",
    "describe_line",
    "with_absolute_root",
]


def with_absolute_root(cfg: DictConfig) -> DictConfig:
    """A copy of a composed config whose ``data.root`` is absolute (so a run's records do not depend on the working directory)."""
    out = copy.deepcopy(cfg)
    root = out.data.get("root") if "data" in out else None
    if root is not None:
        with open_dict(out):
            out.data.root = str(Path(str(root)).expanduser().resolve())
    return out


def dataset_fingerprint(root: str | Path | None, objects: Sequence[str]) -> dict[str, Any] | None:
    """The fingerprint stored in ``root`` restricted to ``objects``; None without a root or a fingerprint (real or older data)."""
    if root is None:
        return None
    stored = load_fingerprint(root)
    return None if stored is None else select_objects(stored, list(objects))


def data_record(data_cfg: Mapping[str, Any], objects: Sequence[str]) -> dict[str, Any]:
    """What a checkpoint keeps about its training data: ``{"config": plain data config, "fingerprint": ... or None}``.

    Example:
        >>> data_record({"name": "real", "root": None, "objects": ["cup"]}, ["cup"])
        {'config': {'name': 'real', 'root': None, 'objects': ['cup']}, 'fingerprint': None}
    """
    cfg = plain(data_cfg)
    return {"config": cfg, "fingerprint": dataset_fingerprint(cfg.get("root"), objects)}


def _label(obj: Mapping[str, Any]) -> str:
    return f"{obj['name']} (obj_id {obj['obj_id']})"


def check_known_objects(
    model_objects: Sequence[Mapping[str, Any]], data_objects: Sequence[Mapping[str, Any]], where: str
) -> None:
    """Raise ``ValueError`` when the data holds an object the model was not trained on (by obj_id and name).

    Args:
        model_objects: the checkpoint's ``objects`` (``obj_id``, ``name``, ...); empty = not recorded (no check).
        data_objects: the evaluated dataset's objects (``obj_id``, ``name``).
        where: the dataset, for the message.

    Example:
        >>> check_known_objects([{"obj_id": 3, "name": "can"}], [{"obj_id": 1, "name": "cup"}], "data/sim")
        Traceback (most recent call last):
        ...
        ValueError: data/sim: the model does not know cup (obj_id 1): it was trained on can (obj_id 3). Evaluate on data of its objects (e.g. data.objects=[can]) or on the training data (leave data.* as the checkpoint has them).
    """
    if not model_objects:
        return
    known = {(int(o["obj_id"]), str(o["name"])) for o in model_objects}
    unknown = [o for o in data_objects if (int(o["obj_id"]), str(o["name"])) not in known]
    if unknown:
        names = ",".join(str(o["name"]) for o in model_objects)
        raise ValueError(
            f"{where}: the model does not know {', '.join(map(_label, unknown))}: it was trained on "
            f"{', '.join(map(_label, model_objects))}. Evaluate on data of its objects (e.g. data.objects=[{names}]) "
            "or on the training data (leave data.* as the checkpoint has them)."
        )


def describe_evaluation(
    datamodule: Any, dataset: Any, split: str, num_rois: int, trained_on: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """What an evaluation evaluates, as plain facts for the printed line and the report.

    Args:
        datamodule: the DataModule (its ``root``: the dataset folder; None = simulated on the fly).
        dataset: the split's dataset (its ``metas``: the objects).
        split: ``"test"`` or ``"val"``.
        num_rois: ROIs that will be evaluated.
        trained_on: the checkpoint's data record (:func:`data_record`), if any.

    Returns:
        ``{"dataset", "objects", "split", "num_rois", "fingerprint", "fingerprint_vs_training"}``:
        ``fingerprint`` is the first 12 hex digits of the hash over the evaluated objects (None without
        one); ``fingerprint_vs_training`` is ``"same"``, ``"differs in <keys>"`` or ``"unknown"``.
    """
    root = getattr(datamodule, "root", None)
    metas = getattr(dataset, "metas", {})
    objects = [{"obj_id": int(m.obj_id), "name": str(m.name)} for m in sorted(metas.values(), key=lambda m: m.obj_id)]
    if root is not None:
        where = str(Path(str(root)).resolve())
    elif hasattr(datamodule, "root"):
        where = "simulated on the fly (no dataset on disk)"
    else:
        where = type(datamodule).__name__
    names = [o["name"] for o in objects]
    fp = dataset_fingerprint(root, names)
    trained_fp = (trained_on or {}).get("fingerprint")
    if fp is None or trained_fp is None:
        versus = "unknown"
    else:
        keys = fingerprint_diff(trained_fp, fp)
        versus = "same" if not keys else "differs in " + ", ".join(keys)
    return {
        "dataset": where,
        "objects": objects,
        "split": split,
        "num_rois": int(num_rois),
        "fingerprint": None if fp is None else fingerprint_hash(fp)[:12],
        "fingerprint_vs_training": versus,
    }


def describe_line(facts: Mapping[str, Any]) -> str:
    """One line for the terminal from :func:`describe_evaluation`'s facts.

    Example:
        >>> describe_line({"dataset": "/d/sim", "objects": [{"obj_id": 3, "name": "can"}], "split": "test",
        ...                "num_rois": 90, "fingerprint": "5c7a2c8f0de7", "fingerprint_vs_training": "same"})
        'evaluating /d/sim, split test: 90 ROIs of can (obj_id 3); dataset fingerprint 5c7a2c8f0de7 (same as the training data)'
    """
    objects = ", ".join(map(_label, facts["objects"])) or "objects not known to the loader"
    if facts["fingerprint"] is None:
        fp = "no dataset fingerprint (real data or rendered before fingerprints)"
    else:
        versus = facts["fingerprint_vs_training"]
        note = {"same": "same as the training data", "unknown": "training data's not recorded"}.get(
            versus, f"training data {versus}"
        )
        fp = f"dataset fingerprint {facts['fingerprint']} ({note})"
    return f"evaluating {facts['dataset']}, split {facts['split']}: {facts['num_rois']} ROIs of {objects}; {fp}"
