"""The study's pictures: ADD(-S) bars per object and variant with seed error bars, and the learning curves of every run."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pppkit.reporting.curves import _smooth, read_metric_series
from pppkit.reporting.pictures import save_figure
from pppkit.study.matrix import StudyRun

__all__ = ["plot_study_bars", "plot_study_curves"]

_SOLVERS = (("patch", "Patch-PnP"), ("ransac", "RANSAC-PnP"))


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_study_bars(summary: Mapping[str, Any], out_png: str | Path) -> Path:
    """Bar chart of mean ADD(-S)@0.1d (%) per object (groups) and variant (bars), one panel per solver.

    Error bars are the standard deviation over seeds (none for a cell with fewer than two
    finished seeds); the seeds' own values are drawn as dots on each bar.

    Args:
        summary: :func:`~pppkit.study.aggregate.aggregate_runs` output.
        out_png: the picture.
    """
    plt = _pyplot()
    cells = summary["cells"]
    objects = list(dict.fromkeys(c["object"] for c in cells))
    variants = list(dict.fromkeys(c["variant"] for c in cells))
    width = 0.8 / max(1, len(variants))
    fig, axes = plt.subplots(
        1, len(_SOLVERS), figsize=(max(6.0, 1.6 * len(objects) * len(_SOLVERS) + 2), 3.8), dpi=110, sharey=True
    )
    for ax, (solver, title) in zip(axes, _SOLVERS):
        for j, variant in enumerate(variants):
            xs, means, errs, dots = [], [], [], []
            for i, obj in enumerate(objects):
                cell = next((c for c in cells if c["object"] == obj and c["variant"] == variant), None)
                stats = (cell or {}).get("figures", {}).get(f"{solver}/add_s@0.1d") or {}
                if not stats.get("n"):
                    continue
                x = i + (j - (len(variants) - 1) / 2) * width
                xs.append(x)
                means.append(100 * stats["mean"])
                errs.append(0.0 if stats["std"] is None else 100 * stats["std"])
                dots += [(x, 100 * v) for v in stats["values"]]
            ax.bar(xs, means, width * 0.9, yerr=errs, capsize=3, label=variant, color=f"C{j}", alpha=0.85)
            if dots:
                ax.plot(*zip(*dots), "k.", ms=3)
        ax.set_xticks(range(len(objects)), objects)
        ax.set_ylim(0, 100)
        ax.set_title(f"{title}: ADD(-S)@0.1d (%)")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8, title="variant")
    fig.suptitle("mean over seeds; error bars: standard deviation over seeds; dots: the seeds", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out_png)


def plot_study_curves(
    study_dir: str | Path,
    runs: Sequence[StudyRun],
    out_png: str | Path,
    val_key: str = "val/patch/add_s@0.1d",
    train_key: str = "train/loss",
) -> Path:
    """Learning curves of every run with a ``logs/metrics.csv``: one column per object, the training
    loss (smoothed, log scale) above and the validation figure below, one colour per variant, one
    line style per seed.

    Args:
        study_dir: the study folder (runs under ``runs/<name>``).
        runs: the study's runs.
        out_png: the picture.
        val_key, train_key: the logged series to draw.
    """
    plt = _pyplot()
    objects = list(dict.fromkeys(r.object for r in runs))
    variants = list(dict.fromkeys(r.variant for r in runs))
    seeds = list(dict.fromkeys(r.seed for r in runs))
    styles = ["-", "--", ":", "-."]
    fig, axes = plt.subplots(
        2, len(objects), figsize=(3.6 * len(objects) + 1, 5.6), dpi=110, squeeze=False, sharex="col"
    )
    for col, obj in enumerate(objects):
        top, bottom = axes[0, col], axes[1, col]
        for run in (r for r in runs if r.object == obj):
            path = Path(study_dir) / "runs" / run.name / "logs" / "metrics.csv"
            if not path.is_file():
                continue
            series = read_metric_series(path)
            style = dict(
                color=f"C{variants.index(run.variant)}", ls=styles[seeds.index(run.seed) % len(styles)], lw=1.2
            )
            train = series.get(train_key, [])
            if train:
                steps, values = zip(*train)
                top.plot(
                    steps, _smooth(list(values), max(1, len(values) // 20)), label=f"{run.variant} s{run.seed}", **style
                )
                top.set_yscale("log")
            val = [(s, v) for s, v in series.get(val_key, []) if not math.isnan(v)]
            if val:
                steps, values = zip(*val)
                bottom.plot(steps, [100 * v for v in values], marker="o", ms=3, **style)
        top.set_title(obj)
        top.grid(alpha=0.3)
        bottom.grid(alpha=0.3)
        bottom.set_ylim(0, 100)
        bottom.set_xlabel("optimisation step")
    axes[0, 0].set_ylabel(f"{train_key} (smoothed)")
    axes[1, 0].set_ylabel(f"{val_key} (%)")
    if axes[0, 0].lines:
        axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out_png)
