"""BOP challenge results CSV: ``scene_id,im_id,obj_id,score,R,t,time`` (R row-major, t in mm, time in s)."""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._json import PathLike, to_list

__all__ = ["bop_dataset_name", "bop_results_filename", "bop_rows", "read_bop_results", "write_bop_results"]

HEADER = ("scene_id", "im_id", "obj_id", "score", "R", "t", "time")
# What the BOP toolkit's ``inout.parse_result_filename`` can split back: it takes the base name up
# to the first '.', the method up to the first '_', then DATASET-SPLIT[-SPLITTYPE] split on '-'.
_PART = {
    "method": re.compile(r"^[A-Za-z0-9-]+$"),  # a '-' inside the method parses
    "dataset": re.compile(r"^[A-Za-z0-9]+$"),
    "split": re.compile(r"^[A-Za-z0-9]+$"),
    "split_type": re.compile(r"^[A-Za-z0-9]+$"),
}


def bop_results_filename(method: str, dataset: str, split: str, split_type: str | None = None) -> str:
    """Challenge file name ``METHOD_DATASET-SPLIT[-SPLITTYPE].csv``.

    The BOP toolkit parses the name back (``inout.parse_result_filename``): the base name up to the
    first ``.``, the method up to the first ``_``, then dataset, split and split type separated by
    ``-``. So every part is letters and digits, and the method may also hold ``-``
    (``pppnet-patch``); ``.`` and ``_`` are refused everywhere. Map a free-form dataset name with
    :func:`bop_dataset_name`.

    Raises:
        ValueError: a part with another character (the part and the value in the message).

    Example:
        >>> bop_results_filename("pppnet-patch", "phocal", "test")
        'pppnet-patch_phocal-test.csv'
    """
    parts = {"method": method, "dataset": dataset, "split": split}
    if split_type is not None:
        parts["split_type"] = split_type
    for name, value in parts.items():
        if not _PART[name].match(value):
            allowed = "letters, digits and '-'" if name == "method" else "letters and digits"
            raise ValueError(
                f"{name} must be {allowed} only (the BOP toolkit parses the file name on '.', '_' and '-'), got {value!r}"
            )
    suffix = f"-{split_type}" if split_type is not None else ""
    return f"{method}_{dataset}-{split}{suffix}.csv"


def bop_dataset_name(name: str) -> str:
    """The dataset part of a BOP file name for a free-form dataset name: ``name`` without every
    character other than letters and digits (``"ppp_real-v2"`` -> ``"ppprealv2"``).

    Raises:
        ValueError: nothing is left.

    Example:
        >>> bop_dataset_name("ppp_real-v2"), bop_dataset_name("sim")
        ('ppprealv2', 'sim')
    """
    out = re.sub(r"[^A-Za-z0-9]", "", str(name))
    if not out:
        raise ValueError(f"dataset name {name!r} has no letter or digit left for a BOP file name")
    return out


def bop_rows(
    scene_id: Any,
    im_id: Any,
    obj_id: Any,
    R: Any,
    t: Any,
    *,
    score: Any = None,
    time: Any = None,
    success: Any = None,
) -> list[dict[str, Any]]:
    """Rows for :func:`write_bop_results` from batched predictions (tensors or arrays).

    Args:
        scene_id: (B,) ints.
        im_id: (B,) ints.
        obj_id: (B,) ints.
        R: (B, 3, 3) rotations.
        t: (B, 3) translations in metres.
        score: (B,) confidences (1.0 when ``None``).
        time: (B,) seconds per image (-1, "unknown" in BOP, when ``None``).
        success: (B,) bool; failed estimates are left out (BOP scores a missing estimate as a miss).

    Returns:
        list of row dicts with keys ``scene_id, im_id, obj_id, score, R (3, 3), t (3,) metres, time``.

    Example:
        >>> import torch
        >>> rows = bop_rows([1], [7], [2], torch.eye(3)[None], torch.tensor([[0.0, 0.0, 0.5]]))
        >>> rows[0]["t"].tolist(), rows[0]["score"], rows[0]["time"]
        ([0.0, 0.0, 0.5], 1.0, -1.0)
    """
    ids = [np.asarray(to_list(x), dtype=np.float64) for x in (scene_id, im_id, obj_id)]
    B = ids[0].size
    Rs = np.asarray(to_list(R), dtype=np.float64)
    ts = np.asarray(to_list(t), dtype=np.float64)
    if any(x.size != B for x in ids) or Rs.size != 9 * B or ts.size != 3 * B:
        raise ValueError(
            f"bop_rows: expected B ids, (B, 3, 3) R and (B, 3) t with B={B}, got sizes {[x.size for x in ids]}, {Rs.size}, {ts.size}"
        )
    scores = np.ones(B) if score is None else np.asarray(to_list(score))
    times = -np.ones(B) if time is None else np.asarray(to_list(time))
    keep = np.ones(B, dtype=bool) if success is None else np.asarray(to_list(success)) > 0
    if scores.size != B or times.size != B or keep.size != B:
        raise ValueError(f"bop_rows: score, time and success must have B={B} entries")
    Rs, ts = Rs.reshape(B, 3, 3), ts.reshape(B, 3)
    return [
        {
            "scene_id": int(ids[0][b]),
            "im_id": int(ids[1][b]),
            "obj_id": int(ids[2][b]),
            "score": float(scores[b]),
            "R": Rs[b],
            "t": ts[b],
            "time": float(times[b]),
        }
        for b in range(B)
        if keep[b]
    ]


def _fmt(values: Iterable[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def write_bop_results(path: PathLike, rows: Iterable[Mapping[str, Any]]) -> None:
    """Write a BOP results CSV (``t`` converted from metres to millimetres).

    Every estimate of one image must carry the same ``time`` (the BOP toolkit rejects the file
    otherwise); ``-1`` means unknown. Non-finite poses are rejected (leave failures out, see
    :func:`bop_rows`).

    Args:
        path: output CSV, best named with :func:`bop_results_filename`.
        rows: dicts with ``scene_id, im_id, obj_id, score, R (3, 3), t (3,) metres, time (s)``.

    Example:
        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), bop_results_filename("pppnet-patch", "phocal", "test"))
        >>> write_bop_results(p, [{"scene_id": 1, "im_id": 3, "obj_id": 2, "score": 0.9,
        ...                        "R": np.eye(3), "t": [0.01, 0.0, 0.5], "time": 0.064}])
        >>> print(open(p).read().splitlines()[1])
        1,3,2,0.9,1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0,10.0 0.0 500.0,0.064
    """
    path = Path(path)
    times: dict[tuple[int, int], float] = {}
    lines = []
    for i, row in enumerate(rows):
        missing = [k for k in HEADER if k not in row]
        if missing:
            raise ValueError(f"{path}: row {i} is missing keys {missing}")
        R = to_list(row["R"])
        t = [v * 1e3 for v in to_list(row["t"])]
        if len(R) != 9 or len(t) != 3:
            raise ValueError(f"{path}: row {i}: R must have 9 and t 3 values, got {len(R)} and {len(t)}")
        if not all(math.isfinite(v) for v in R + t):
            raise ValueError(f"{path}: row {i} has a non-finite pose (leave failed estimates out)")
        key = (int(row["scene_id"]), int(row["im_id"]))
        time = float(row["time"])
        if times.setdefault(key, time) != time:
            raise ValueError(
                f"{path}: row {i}: scene {key[0]} image {key[1]} has times {times[key]} and {time}; BOP needs one time per image"
            )
        lines.append([key[0], key[1], int(row["obj_id"]), repr(float(row["score"])), _fmt(R), _fmt(t), repr(time)])
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(HEADER)
        writer.writerows(lines)


def read_bop_results(path: PathLike) -> list[dict[str, Any]]:
    """Read a BOP results CSV (``t`` converted from millimetres to metres).

    Returns:
        list of dicts ``scene_id, im_id, obj_id (int), score, time (float), R (3, 3), t (3,) metres``.

    Raises:
        ValueError: wrong header or a malformed line (file and line number in the message).

    Example:
        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "m_d-test.csv")
        >>> write_bop_results(p, [{"scene_id": 1, "im_id": 3, "obj_id": 2, "score": 1, "R": np.eye(3), "t": [0, 0, 0.5], "time": -1}])
        >>> read_bop_results(p)[0]["t"].tolist()
        [0.0, 0.0, 0.5]
    """
    path = Path(path)
    out = []
    with path.open("r", newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != HEADER:
            raise ValueError(f"{path}: expected header {','.join(HEADER)}, got {header}")
        for line_no, fields in enumerate(reader, start=2):
            if not fields:
                continue
            if len(fields) != len(HEADER):
                raise ValueError(f"{path}: line {line_no}: expected {len(HEADER)} fields, got {len(fields)}")
            try:
                R = np.array(fields[4].split(), dtype=np.float64)
                t = np.array(fields[5].split(), dtype=np.float64)
                row = {
                    "scene_id": int(fields[0]),
                    "im_id": int(fields[1]),
                    "obj_id": int(fields[2]),
                    "score": float(fields[3]),
                    "time": float(fields[6]),
                }
            except ValueError as err:
                raise ValueError(f"{path}: line {line_no}: {err}") from err
            if R.size != 9 or t.size != 3:
                raise ValueError(f"{path}: line {line_no}: R must have 9 and t 3 values, got {R.size} and {t.size}")
            row["R"] = R.reshape(3, 3)
            row["t"] = t * 1e-3
            out.append(row)
    return out
