"""``report.md`` / ``report.json``: Patch-PnP and RANSAC-PnP side by side, errors, normals, time per stage."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pppkit.metrics import PoseEvaluator
    from pppkit.reporting.result import EvalResult

__all__ = [
    "METHOD_TITLES",
    "STAGE_TITLES",
    "build_report",
    "evaluator_markdown",
    "primary_score",
    "recall_table",
    "write_report",
]

METHOD_TITLES = {"patch": "Patch-PnP", "ransac": "RANSAC-PnP"}
STAGE_TITLES = {"network": "network", "patch": "Patch-PnP", "ransac": "RANSAC-PnP"}
THRESHOLDS = (0.02, 0.05, 0.1)


def _pct(v: Any) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100.0 * v:.1f}"


def _num(v: Any, fmt: str = ".2f") -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def recall_table(metrics: Mapping[str, Any], methods: Sequence[str], thresholds: Sequence[float] = THRESHOLDS) -> str:
    """Markdown table: per object (and mean) ADD(-S) recall (%) at each threshold, solvers side by side.

    Args:
        metrics: ``PoseEvaluator.to_json()``.
        methods: solvers to show, in column order.
        thresholds: fractions of the diameter.

    Example:
        >>> m = {"methods": {"patch": {"objects": {"cup": {"add_s@0.1d": 0.5}}, "mean": {"add_s@0.1d": 0.5}}}}
        >>> print(recall_table(m, ["patch"], [0.1]))
        | object | Patch-PnP 0.1d |
        |---|---:|
        | cup | 50.0 |
        | **mean** | 50.0 |
    """
    header = [f"{METHOD_TITLES.get(m, m)} {k:g}d" for m in methods for k in thresholds]
    lines = ["| object | " + " | ".join(header) + " |", "|---|" + "---:|" * len(header)]
    names = sorted({n for m in methods for n in metrics["methods"][m]["objects"]})
    rows = [(n, [metrics["methods"][m]["objects"].get(n, {}) for m in methods]) for n in names]
    rows.append(("**mean**", [metrics["methods"][m]["mean"] for m in methods]))
    for name, per_method in rows:
        cells = [_pct(s.get(f"add_s@{k:g}d")) for s in per_method for k in thresholds]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _errors_table(metrics: Mapping[str, Any], methods: Sequence[str]) -> str:
    cols = ["N", "failures", "rot. err mean / median (°)", "trans. err mean / median (cm)", "5°5cm (%)", "time (ms)"]
    lines = ["| solver | object | " + " | ".join(cols) + " |", "|---|---|" + "---:|" * len(cols)]
    for m in methods:
        r = metrics["methods"][m]
        for name, s in [*r["objects"].items(), ("**mean**", r["mean"])]:
            cm = lambda v: None if v is None else 100 * v  # noqa: E731
            lines.append(
                f"| {METHOD_TITLES.get(m, m)} | {name} | {s.get('n', '–')} | {s.get('failures', '–')} | "
                f"{_num(s.get('re_mean'))} / {_num(s.get('re_median'))} | {_num(cm(s.get('te_mean')))} / {_num(cm(s.get('te_median')))} | "
                f"{_pct(s.get('5deg5cm'))} | {_num(s.get('time_ms'), '.1f')} |"
            )
    return "\n".join(lines)


def _per_object_table(
    part: Mapping[str, Any], columns: list[str], cells: Callable[[Mapping[str, Any]], list[str]]
) -> str:
    """A Markdown table with one row per object of ``part`` (``{"objects": ..., "all": ...}``) and a last ``all`` row."""
    lines = ["| object | " + " | ".join(columns) + " |", "|---|" + "---:|" * len(columns)]
    for name, s in [*part["objects"].items(), ("**all**", part["all"])]:
        lines.append(f"| {name} | " + " | ".join(cells(s)) + " |")
    return "\n".join(lines)


def _normals_table(normals: Mapping[str, Any]) -> str:
    return _per_object_table(
        normals,
        ["pixels", "mean (°)", "median (°)", "< 11.25° (%)", "< 22.5° (%)", "< 30° (%)"],
        lambda s: (
            [str(s.get("pixels", 0)), _num(s.get("mean")), _num(s.get("median"))]
            + [_num(s.get(k), ".1f") for k in ("pct_11_25", "pct_22_5", "pct_30")]
        ),
    )


def _masks_table(masks: Mapping[str, Any]) -> str:
    return _per_object_table(
        masks,
        ["ROIs", "IoU (%)", "predicted cells", "GT cells", "empty predictions (%)"],
        lambda s: (
            [str(s.get("rois", 0)), _pct(s.get("iou")), _num(s.get("pred_cells"), ".1f")]
            + [_num(s.get("gt_cells"), ".1f"), _pct(s.get("empty_pred"))]
        ),
    )


def _timing_table(timing: Mapping[str, float]) -> str:
    stages = [s for s in STAGE_TITLES if s in timing]
    network = timing.get("network", 0.0)
    header = [STAGE_TITLES[s] for s in stages] + [
        f"total with {METHOD_TITLES[m]}" for m in ("patch", "ransac") if m in timing
    ]
    cells = [_num(timing[s], ".1f") for s in stages] + [
        _num(network + timing[m], ".1f") for m in ("patch", "ransac") if m in timing
    ]
    return "\n".join(["| " + " | ".join(header) + " |", "|" + "---:|" * len(header), "| " + " | ".join(cells) + " |"])


def build_report(result: EvalResult, info: Mapping[str, Any]) -> dict[str, Any]:
    """The ``report.json`` content: run info, full metrics, per-stage time, and a compact summary."""
    methods = list(result.metrics["methods"])
    summary: dict[str, Any] = {}
    for m in methods:
        mean = result.metrics["methods"][m]["mean"]
        summary[m] = {
            k: mean.get(k) for k in [*(f"add_s@{t:g}d" for t in THRESHOLDS), "re_median", "te_median", "failures", "n"]
        }
    summary["normals"] = dict(result.metrics["normals"]["all"])
    summary["masks"] = dict(result.metrics["masks"]["all"])
    return {
        "info": dict(info),
        "summary": summary,
        "timing_ms_per_roi": dict(result.timing_ms),
        "metrics": result.metrics,
        "files": {k: str(v) for k, v in result.files.items()},
    }


def primary_score(report: Mapping[str, Any], method: str) -> float | None:
    """Mean ADD(-S) recall at 0.1 d of ``method`` (None when it was not evaluated)."""
    value = report["summary"].get(method, {}).get("add_s@0.1d")
    return None if value is None else float(value)


def write_report(
    out_dir: str | Path, result: EvalResult, info: Mapping[str, Any]
) -> tuple[dict[str, Any], dict[str, Path]]:
    """Write ``report.json`` and ``report.md`` into ``out_dir``.

    Args:
        out_dir: run directory.
        result: from :func:`~pppkit.reporting.evaluation.evaluate`.
        info: run facts shown at the top (checkpoint, split, number of ROIs, ...).

    Returns:
        ``(report dict, {"report_md": path, "report_json": path})``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = build_report(result, info)
    methods = list(result.metrics["methods"])
    facts = "\n".join(f"- {k}: `{v}`" for k, v in info.items())
    listed = [f"- {k}: `{_relative(v, out)}`" for k, v in result.files.items()]
    pictures = [f"![{k}]({_relative(v, out)})" for k, v in result.files.items() if Path(v).suffix.lower() == ".png"]
    md = [
        "# PPP-Net evaluation report",
        "",
        facts,
        "",
        "## ADD(-S) recall (%) — learned Patch-PnP and classical RANSAC-PnP on the predicted NOCS",
        "",
        "ADD for asymmetric objects, ADD-S for symmetric ones; a failed estimate counts as a miss.",
        "",
        recall_table(result.metrics, methods),
        "",
        "## Pose errors (successful estimates)",
        "",
        _errors_table(result.metrics, methods),
        "",
        "## Normal errors (predicted vs GT, GT mask)",
        "",
        _normals_table(result.metrics["normals"])
        if result.metrics["normals"]["all"].get("pixels")
        else "(no normals head in this variant)",
        "",
        "## Mask head (sigmoid > 0.5 against the GT mask on the output grid; RANSAC-PnP reads the predicted cells)",
        "",
        _masks_table(result.metrics["masks"]),
        "",
        "## Time per ROI (ms, median over batches)",
        "",
        _timing_table(result.timing_ms),
        "",
        "## Pictures",
        "",
        *(f"{p}\n" for p in pictures),
        "## Files",
        "",
        *listed,
        "",
        "## All figures (PoseEvaluator)",
        "",
        result.details_md,
    ]
    paths = {"report_md": out / "report.md", "report_json": out / "report.json"}
    paths["report_md"].write_text("\n".join(md), encoding="utf-8")
    paths["report_json"].write_text(
        json.dumps(report, indent=2, allow_nan=False, default=_json_default), encoding="utf-8"
    )
    return report, paths


def _relative(path: str | Path, start: Path) -> str:
    """``path`` relative to ``start`` with forward slashes (Markdown links that survive moving the run directory)."""
    return Path(os.path.relpath(Path(path).resolve(), start.resolve())).as_posix()


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def evaluator_markdown(ev: PoseEvaluator) -> str:
    """Markdown tables of a :class:`~pppkit.metrics.PoseEvaluator`'s results (rates in percent).

    ADD(-S)@0.1d per object with the methods side by side, one detail table per method (counts,
    recalls, rotation / translation errors, 5°5cm, projection, BOP average recalls, time), and the
    normal errors when any were added.

    Example:
        >>> import torch
        >>> from pppkit.metrics import PoseEstimates, PoseEvaluator, PoseTargets
        >>> ev = PoseEvaluator(methods=("patch",), object_names={1: "cup"}, bop_errors=False)
        >>> R, t = torch.eye(3)[None], torch.tensor([[0.0, 0.0, 0.5]])
        >>> K = torch.tensor([[[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]])
        >>> targets = PoseTargets(torch.tensor([1]), R, t, torch.rand(1, 50, 3) * 0.1, torch.tensor([0.15]), torch.tensor([False]), K)
        >>> ev.update("patch", PoseEstimates(R, t, torch.tensor([True])), targets)
        >>> print(evaluator_markdown(ev).splitlines()[0])
        ### ADD(-S) recall (%) at 0.1·d
    """
    res = ev.compute()
    ids = sorted({o for r in res["methods"].values() for o in r["objects"]})
    main_k = 0.1 if 0.1 in ev.thresholds else ev.thresholds[-1]
    key = f"add_s@{main_k:g}d"
    lines = [
        f"### ADD(-S) recall (%) at {main_k:g}·d",
        "",
        "| object | " + " | ".join(ev.methods) + " |",
        "|---|" + "---:|" * len(ev.methods),
    ]
    for o in ids:
        cells = [
            _pct(res["methods"][m]["objects"][o][key]) if o in res["methods"][m]["objects"] else "–" for m in ev.methods
        ]
        lines.append(f"| {ev.object_names.get(o, str(o))} | " + " | ".join(cells) + " |")
    lines.append(
        "| **mean** | " + " | ".join(_pct(res["methods"][m]["mean"].get(key, math.nan)) for m in ev.methods) + " |"
    )
    cols = (
        ["N", "fail"]
        + [f"ADD(-S)@{k:g}d" for k in ev.thresholds]
        + ["Re mean (°)", "Re med (°)", "te mean (cm)", "te med (cm)", "5°5cm", "Proj@5px"]
    )
    if ev.bop_errors:
        cols += ["AR_MSSD", "AR_MSPD"]
    cols.append("time (ms)")
    for m in ev.methods:
        lines += ["", f"### {m}", "", "| object | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
        r = res["methods"][m]
        for name, s in [(ev.object_names.get(o, str(o)), v) for o, v in r["objects"].items()] + (
            [("**mean**", r["mean"])] if r["mean"] else []
        ):
            cells = [str(s["n"]), str(s["failures"])] + [_pct(s[f"add_s@{k:g}d"]) for k in ev.thresholds]
            cells += [
                _num(s["re_mean"]),
                _num(s["re_median"]),
                _num(100 * s["te_mean"]),
                _num(100 * s["te_median"]),
                _pct(s["5deg5cm"]),
                _pct(s["proj@5px"]),
            ]
            if ev.bop_errors:
                cells += [_pct(s["ar_mssd"]), _pct(s["ar_mspd"])]
            cells.append(_num(s["time_ms"], ".1f"))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for part, title, table, count in (
        ("normals", "Normals", _normals_table, "pixels"),
        ("masks", "Mask head", _masks_table, "rois"),
    ):
        if res[part]["all"][count]:
            named = {ev.object_names.get(o, str(o)): v for o, v in res[part]["objects"].items()}
            lines += ["", f"### {title}", "", table({"objects": named, "all": res[part]["all"]})]
    return "\n".join(lines) + "\n"
