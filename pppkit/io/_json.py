"""JSON helpers shared by the BOP readers/writers: errors that name the file and the key."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pppkit._units import BOP_UNITS, metres_per_unit

PathLike = str | Path


def unit_scale(unit: str) -> float:
    """Metres per on-disk unit (``"mm"`` or ``"m"``)."""
    return metres_per_unit(unit, allowed=BOP_UNITS)


def read_json(path: PathLike) -> Any:
    """Load a JSON file; corrupt content raises ``ValueError`` naming the file."""
    path = Path(path)
    try:
        with path.open("r", encoding="utf-8") as f:
            return json.load(f)
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: invalid JSON ({err})") from err


def write_json(path: PathLike, data: Any) -> None:
    """Write JSON (parent folders created), one top-level entry per line block, 2-space indent."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", encoding="utf-8") as f:
        json.dump(data, f, indent=2)
        f.write("\n")


def int_keyed(data: Any, path: PathLike, what: str) -> dict[int, Any]:
    """Top-level ``{"<int>": value}`` mapping with int keys, sorted."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a JSON object of {what}, got {type(data).__name__}")
    out = {}
    for key, value in data.items():
        try:
            out[int(key)] = value
        except (TypeError, ValueError) as err:
            raise ValueError(f"{path}: key {key!r} is not an integer {what}") from err
    return dict(sorted(out.items()))


def get_key(entry: Any, key: str, path: PathLike, where: str) -> Any:
    """``entry[key]`` or a ``ValueError`` naming file, location and key."""
    if not isinstance(entry, Mapping):
        raise ValueError(f"{path}: {where} must be a JSON object, got {type(entry).__name__}")
    if key not in entry:
        raise ValueError(f"{path}: {where} is missing key {key!r}")
    return entry[key]


def numbers(value: Any, count: int, path: PathLike, where: str) -> np.ndarray:
    """``count`` finite numbers as a float64 array, else a ``ValueError`` naming file and key."""
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: {where} must be {count} numbers, got {value!r}") from err
    if arr.size != count:
        raise ValueError(f"{path}: {where} must be {count} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{path}: {where} contains non-finite values: {value!r}")
    return arr


def number(value: Any, path: PathLike, where: str) -> float:
    """One finite number, else a ``ValueError`` naming file and key."""
    arr = numbers(value, 1, path, where)
    return float(arr[0])


def to_list(x: Any) -> list[float]:
    """Flatten an array-like (numpy, torch, list) to a list of Python floats."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return [float(v) for v in np.asarray(x, dtype=np.float64).reshape(-1)]


def integer(value: Any, path: PathLike, where: str) -> int:
    """One integral number (e.g. an object id), else a ``ValueError`` naming file and key."""
    x = number(value, path, where)
    if not x.is_integer():
        raise ValueError(f"{path}: {where} must be an integer, got {value!r}")
    return int(x)
