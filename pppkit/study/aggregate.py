"""A study's figures: each finished run's test report read back, then mean and spread over seeds per object and variant."""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pppkit.study.matrix import StudyRun
from pppkit.study.state import read_run_record

__all__ = ["FIGURES", "SPREAD", "aggregate_runs", "compare_to_reference", "read_run_figures", "spread"]

#: Figures taken from each run: name -> (section of report.json's summary, key). Recalls are in [0, 1].
FIGURES: dict[str, tuple[str, str]] = {
    **{
        f"{solver}/{key}": (solver, key)
        for solver in ("patch", "ransac")
        for key in ("add_s@0.1d", "add_s@0.05d", "re_median", "te_median")
    },
    "normals/mean": ("normals", "mean"),
    "normals/median": ("normals", "median"),
    "normals/pct_11_25": ("normals", "pct_11_25"),
    "mask/iou": ("masks", "iou"),
    "mask/empty_pred": ("masks", "empty_pred"),
}

#: What the spread over seeds is.
SPREAD = "sample standard deviation over seeds (ddof = 1; none for one seed), with min and max"


def _number(value: Any) -> float | None:
    """A finite float, or None (missing figures and NaN, e.g. normal errors of a variant without a normals head)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def read_run_figures(run_dir: str | Path) -> dict[str, float | None] | None:
    """The figures of a finished run (``run.json`` + its test ``report.json``), or None if it has not finished.

    Returns:
        ``{figure: value}`` for every key of :data:`FIGURES`, plus ``steps`` (final global step),
        ``wall_s`` (training wall time, validation included) and ``samples_per_s`` (training samples
        per second of training time, validation excluded), summed over the timed segments.
    """
    run_dir = Path(run_dir)
    record = read_run_record(run_dir)
    if record is None:
        return None
    report = json.loads((run_dir / record.get("report", "eval/report.json")).read_text(encoding="utf-8"))
    summary = report["summary"]
    figures = {name: _number(summary.get(section, {}).get(key)) for name, (section, key) in FIGURES.items()}
    timing = record.get("timing") or {}
    figures["steps"] = _number(record.get("global_step"))
    figures["wall_s"] = _number(timing.get("wall_s"))
    figures["samples_per_s"] = _number(timing.get("samples_per_s"))
    return figures


def spread(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean and spread of the known values (None dropped): ``n``, ``mean``, ``std`` (ddof = 1), ``min``, ``max``.

    Example:
        >>> s = spread([0.5, None, 0.7])
        >>> s["n"], round(s["mean"], 6), round(s["std"], 6), s["min"], s["max"]
        (2, 0.6, 0.141421, 0.5, 0.7)
        >>> spread([None])["mean"] is None
        True
    """
    known = [float(v) for v in values if v is not None]
    if not known:
        return {"n": 0, "mean": None, "std": None, "min": None, "max": None, "values": []}
    return {
        "n": len(known),
        "mean": statistics.fmean(known),
        "std": statistics.stdev(known) if len(known) > 1 else None,
        "min": min(known),
        "max": max(known),
        "values": known,
    }


def aggregate_runs(
    runs: Sequence[StudyRun], figures: Mapping[str, Mapping[str, float | None] | None]
) -> dict[str, Any]:
    """Per object and variant, mean and spread over seeds of every figure of the runs that finished.

    Args:
        runs: the study's runs (:func:`~pppkit.study.matrix.expand_study`).
        figures: run name -> its figures (:func:`read_run_figures`), None or absent for a run that has not finished.

    Returns:
        ``{"spread": SPREAD, "cells": [...], "runs": [...], "missing": [run names], "steps": sorted distinct
        final steps}``; a cell holds ``object``, ``variant``, ``seeds`` (finished), ``missing`` (run
        names) and ``figures`` (name -> :func:`spread`).
    """
    cells = []
    pairs = list(dict.fromkeys((r.object, r.variant) for r in runs))
    for obj, variant in pairs:
        members = [r for r in runs if (r.object, r.variant) == (obj, variant)]
        done = [r for r in members if figures.get(r.name) is not None]
        names = sorted({k for r in done for k in figures[r.name]})
        cells.append(
            {
                "object": obj,
                "variant": variant,
                "seeds": [r.seed for r in done],
                "missing": [r.name for r in members if figures.get(r.name) is None],
                "figures": {k: spread([figures[r.name].get(k) for r in done]) for k in names},
            }
        )
    rows = [
        {
            "name": r.name,
            "object": r.object,
            "variant": r.variant,
            "seed": r.seed,
            "finished": figures.get(r.name) is not None,
            **(figures.get(r.name) or {}),
        }
        for r in runs
    ]
    steps = sorted({int(row["steps"]) for row in rows if row.get("steps") is not None})
    return {
        "spread": SPREAD,
        "cells": cells,
        "runs": rows,
        "missing": [r.name for r in runs if figures.get(r.name) is None],
        "steps": steps,
    }


def compare_to_reference(
    cells: Sequence[Mapping[str, Any]], reference: str, figure: str = "patch/add_s@0.1d"
) -> list[dict[str, Any]]:
    """Per object, each variant's ``figure`` against the ``reference`` variant's, over the finished seeds.

    Args:
        cells: the ``cells`` of :func:`aggregate_runs`.
        reference: the variant the others are compared with (e.g. ``rgb``).
        figure: the figure compared.

    Returns:
        One row per (object, variant other than the reference) where both have a finished seed:
        ``object``, ``variant``, ``reference``, ``delta`` (mean minus the reference's mean),
        ``n`` and ``n_reference`` (seeds), and ``separated``: every seed of one lies beyond every
        seed of the other (``min > max`` or ``max < min``), i.e. the difference exceeds the seed
        spread; False with a single seed on either side.

    Example:
        >>> fig = lambda *v: {"patch/add_s@0.1d": spread(list(v))}
        >>> cells = [{"object": "fork", "variant": "rgb", "figures": fig(0.10, 0.12)},
        ...          {"object": "fork", "variant": "full", "figures": fig(0.20, 0.18)}]
        >>> row = compare_to_reference(cells, "rgb")[0]
        >>> round(row["delta"], 3), row["separated"]
        (0.08, True)
    """
    by_key = {(c["object"], c["variant"]): c["figures"].get(figure) for c in cells}
    rows = []
    for cell in cells:
        obj, variant = cell["object"], cell["variant"]
        ours, ref = by_key[(obj, variant)], by_key.get((obj, reference))
        if variant == reference or not ours or not ref or not ours["n"] or not ref["n"]:
            continue
        several = ours["n"] > 1 and ref["n"] > 1
        rows.append(
            {
                "object": obj,
                "variant": variant,
                "reference": reference,
                "figure": figure,
                "delta": ours["mean"] - ref["mean"],
                "n": ours["n"],
                "n_reference": ref["n"],
                "separated": several and (ours["min"] > ref["max"] or ours["max"] < ref["min"]),
            }
        )
    return rows
