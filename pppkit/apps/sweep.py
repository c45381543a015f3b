"""A table across the jobs of a ``pppkit-train`` multirun, written into the sweep folder.

:class:`SweepTable` is a Hydra callback (``hydra.callbacks`` in ``conf/train.yaml``): when a
multirun ends it writes ``<sweep dir>/summary.md`` with one row per job: its overrides, the
test split's mean ADD(-S) recall at 0.1 d per solver (%) and its ROI count, read from each job's
``eval/report.json``; a job without a report (failed, or ``eval_after_fit=false``) says so.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from hydra.experimental.callback import Callback

__all__ = ["SweepTable", "sweep_rows", "write_sweep_table"]

SUMMARY_FILE = "summary.md"


def _job_dirs(sweep_dir: Path) -> list[Path]:
    # a job's folder is hydra.sweep.subdir: <n>/ for pppkit-train, runs/<name>/ for pppkit-study
    jobs = [p.parent.parent for p in sweep_dir.rglob(".hydra/overrides.yaml") if p.parent.parent != sweep_dir]
    return sorted(jobs, key=lambda p: (not p.name.isdigit(), int(p.name) if p.name.isdigit() else 0, p.name))


def sweep_rows(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """One row per job: ``{"job", "overrides", "rois", "<solver>": recall in %, or None}`` (``"report": False`` without one)."""
    rows = []
    for job in _job_dirs(Path(sweep_dir)):
        overrides = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text()) or []
        row: dict[str, Any] = {"job": job.name, "overrides": " ".join(overrides), "report": False}
        report_path = job / "eval" / "report.json"
        if report_path.is_file():
            report = json.loads(report_path.read_text())
            row["report"] = True
            row["rois"] = report.get("info", {}).get("num_rois")
            for method, figures in report.get("summary", {}).items():
                if method in ("normals", "masks"):  # not solvers
                    continue
                value = figures.get("add_s@0.1d")
                row[method] = None if value is None else 100.0 * float(value)
        rows.append(row)
    return rows


def write_sweep_table(sweep_dir: str | Path) -> Path:
    """Write ``summary.md`` (the table of :func:`sweep_rows`) into ``sweep_dir``; returns its path."""
    sweep_dir = Path(sweep_dir)
    rows = sweep_rows(sweep_dir)
    solvers = sorted({k for r in rows for k in r if k not in ("job", "overrides", "report", "rois")})
    head = ["job", "overrides", "test ROIs", *(f"{s} ADD(-S)@0.1d (%)" for s in solvers)]
    lines = [
        f"# Multirun summary: {sweep_dir}",
        "",
        "Mean ADD(-S) recall at 0.1 d on each job's test split (its `eval/report.md` has the rest).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        if not r["report"]:
            cells = [
                r["job"],
                f"`{r['overrides']}`",
                "no report (failed, or eval_after_fit=false)",
                *[""] * len(solvers),
            ]
        else:
            figures = ["n/a" if r.get(s) is None else f"{r[s]:.1f}" for s in solvers]
            cells = [r["job"], f"`{r['overrides']}`", str(r.get("rois")), *figures]
        lines.append("| " + " | ".join(cells) + " |")
    path = sweep_dir / SUMMARY_FILE
    path.write_text("\n".join(lines) + "\n")
    return path


class SweepTable(Callback):
    """Hydra callback: at the end of a multirun, :func:`write_sweep_table` into the sweep folder and print its path."""

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        path = write_sweep_table(Path(config.hydra.sweep.dir))
        print(f"multirun summary across {len(sweep_rows(path.parent))} jobs: {path}")
