"""``study.md`` and ``study.json``: the aggregated figures as a table per object and variant, and one row per run."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["format_spread", "study_markdown", "write_study_files"]


def format_spread(stats: Mapping[str, Any] | None, scale: float = 1.0, digits: int = 1) -> str:
    """A cell ``mean ± std (min–max)`` of :func:`~pppkit.study.aggregate.spread` figures; ``–`` when nothing is known.

    Example:
        >>> format_spread({"n": 2, "mean": 0.6, "std": 0.1414, "min": 0.5, "max": 0.7}, scale=100)
        '60.0 ± 14.1 (50.0–70.0)'
        >>> format_spread({"n": 1, "mean": 0.5, "std": None, "min": 0.5, "max": 0.5}, scale=100), format_spread(None)
        ('50.0', '–')
    """
    if not stats or not stats.get("n"):
        return "–"
    mean = f"{scale * stats['mean']:.{digits}f}"
    if stats["n"] < 2:
        return mean
    return f"{mean} ± {scale * stats['std']:.{digits}f} ({scale * stats['min']:.{digits}f}–{scale * stats['max']:.{digits}f})"


def _value(v: Any, scale: float = 1.0, digits: int = 1) -> str:
    return "–" if v is None else f"{scale * float(v):.{digits}f}"


def _comparison_lines(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The ``study.md`` section of :func:`~pppkit.study.aggregate.compare_to_reference` rows (none without rows)."""
    if not rows:
        return []
    ref = rows[0]["reference"]
    lines = [
        "",
        f"## Difference to `{ref}` (Patch-PnP ADD(-S)@0.1d, points)",
        "",
        "Separated: every seed of one variant lies beyond every seed of the other (needs two seeds on each side).",
        "",
        f"| object | variant | − {ref} | seeds | separated |",
        "|---|---|---:|---:|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['object']} | {row['variant']} | {100 * row['delta']:+.1f} | {row['n']} vs {row['n_reference']} | "
            f"{'yes' if row['separated'] else 'no'} |"
        )
    return lines


def study_markdown(summary: Mapping[str, Any], pictures: Sequence[str] = ()) -> str:
    """The ``study.md`` text of an aggregated study (:func:`~pppkit.study.aggregate.aggregate_runs` plus ``study``, ``experiment``).

    Args:
        summary: the aggregate with ``study`` (name, objects, variants, seeds) and ``experiment``.
        pictures: file names next to ``study.md`` to embed.
    """
    study = summary["study"]
    runs, missing, steps = summary["runs"], summary["missing"], summary["steps"]
    if len(steps) > 1:
        step_line = f"- **the runs differ in optimisation steps: {steps}** (a comparison needs equal steps: rerun or resume the short ones)"
    else:
        step_line = f"- optimisation steps per finished run: {steps[0] if steps else '–'}"
    lines = [
        f"# Study `{study['name']}` (experiment={summary['experiment']})",
        "",
        f"- objects: {', '.join(study['objects'])}; variants: {', '.join(study['variants'])}; seeds: {', '.join(map(str, study['seeds']))}",
        f"- runs: {len(runs)}, finished {len(runs) - len(missing)}"
        + (f", **missing: {', '.join(missing)}**" if missing else ""),
        step_line,
        "- each run: the checkpoint chosen on the validation split (taken from the training frames), the test split evaluated once",
        f"- spread: {summary['spread']}",
        "",
        "## ADD(-S) recall at 0.1 d (%) and normal errors, per object and variant",
        "",
        "Patch-PnP (learned) and RANSAC-PnP (classical, on the same predicted NOCS) from the same network.",
        "",
        "| object | variant | seeds | Patch-PnP | RANSAC-PnP | normals mean (°) | median (°) | < 11.25° (%) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for cell in summary["cells"]:
        f = cell["figures"]
        seeds = f"{len(cell['seeds'])}/{len(cell['seeds']) + len(cell['missing'])}"
        lines.append(
            f"| {cell['object']} | {cell['variant']} | {seeds} | {format_spread(f.get('patch/add_s@0.1d'), 100)} | "
            f"{format_spread(f.get('ransac/add_s@0.1d'), 100)} | {format_spread(f.get('normals/mean'))} | "
            f"{format_spread(f.get('normals/median'))} | {format_spread(f.get('normals/pct_11_25'))} |"
        )
    lines += _comparison_lines(summary.get("comparison") or [])
    lines += [
        "",
        "## Runs",
        "",
        "Wall time: training with its validations; samples/s: training samples per second of training (validation excluded).",
        "",
        "| run | finished | steps | wall (s) | samples/s | Patch-PnP 0.1d (%) | RANSAC-PnP 0.1d (%) | rot. err. median, Patch-PnP (°) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in runs:
        lines.append(
            f"| {row['name']} | {'yes' if row['finished'] else '**missing**'} | {_value(row.get('steps'), digits=0)} | "
            f"{_value(row.get('wall_s'), digits=0)} | {_value(row.get('samples_per_s'))} | {_value(row.get('patch/add_s@0.1d'), 100)} | "
            f"{_value(row.get('ransac/add_s@0.1d'), 100)} | {_value(row.get('patch/re_median'))} |"
        )
    if pictures:
        lines += ["", "## Pictures", "", *(f"![{Path(p).stem}]({p})" for p in pictures)]
    return "\n".join(lines) + "\n"


def write_study_files(
    study_dir: str | Path, summary: Mapping[str, Any], pictures: Sequence[str] = ()
) -> dict[str, Path]:
    """Write ``study.json`` (the whole aggregate) and ``study.md`` into ``study_dir``; returns their paths."""
    out = Path(study_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": out / "study.json", "md": out / "study.md"}
    files["json"].write_text(json.dumps(summary, indent=2), encoding="utf-8")
    files["md"].write_text(study_markdown(summary, pictures), encoding="utf-8")
    return files
