"""Rebuild a study's outputs from whatever runs finished: ``study.json``, ``study.md``, ``study.png``, ``curves.png``."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pppkit.study.aggregate import aggregate_runs, compare_to_reference, read_run_figures
from pppkit.study.matrix import expand_study
from pppkit.study.plots import plot_study_bars, plot_study_curves
from pppkit.study.tables import write_study_files

__all__ = ["write_study"]


def write_study(
    study_dir: str | Path, study: Mapping[str, Any], experiment: str | None, val_key: str = "val/patch/add_s@0.1d"
) -> dict[str, Path]:
    """Aggregate the finished runs under ``<study_dir>/runs/`` and write the study's files; missing runs are marked.

    Args:
        study_dir: the study folder.
        study: the study config (``conf/study/*.yaml``).
        experiment: the experiment the study ran with (shown in ``study.md``).
        val_key: the validation series of the learning curves.

    Returns:
        ``{"json", "md", "bars", "curves"}`` paths.
    """
    study_dir = Path(study_dir)
    runs = expand_study(study)
    summary = aggregate_runs(runs, {r.name: read_run_figures(study_dir / "runs" / r.name) for r in runs})
    summary["study"] = {
        "name": str(study.get("name")),
        "objects": list(dict.fromkeys(r.object for r in runs)),
        "variants": {name: list(study["variants"][name] or []) for name in dict.fromkeys(r.variant for r in runs)},
        "seeds": list(dict.fromkeys(r.seed for r in runs)),
    }
    summary["experiment"] = experiment
    reference = study.get("reference") or next(iter(summary["study"]["variants"]), None)
    summary["comparison"] = compare_to_reference(summary["cells"], reference) if reference else []
    bars = plot_study_bars(summary, study_dir / "study.png")
    curves = plot_study_curves(study_dir, runs, study_dir / "curves.png", val_key=val_key)
    files = write_study_files(study_dir, summary, [bars.name, curves.name])
    finished = len(runs) - len(summary["missing"])
    print(f"pppkit-study: {finished}/{len(runs)} runs finished; {files['md']}", flush=True)
    return {**files, "bars": bars, "curves": curves}
