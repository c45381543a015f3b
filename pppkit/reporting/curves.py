"""Learning curves from Lightning's ``metrics.csv``: read the logged series and plot them."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from pppkit._errors import MissingFileError
from pppkit.reporting.pictures import save_figure

__all__ = ["plot_learning_curve", "read_metric_series"]


def read_metric_series(path: str | Path) -> dict[str, list[tuple[int, float]]]:
    """Every logged metric of a CSVLogger ``metrics.csv`` as ``{name: [(step, value), ...]}``.

    Empty cells (a metric not logged in that row) are skipped; rows are kept in file order.

    Args:
        path: ``<run>/logs/metrics.csv``.

    Raises:
        FileNotFoundError: no file at ``path``; ValueError: no ``step`` column.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "metrics.csv")
        >>> _ = open(f, "w").write("epoch,step,train/loss,val/x\\n0,9,1.5,\\n0,9,,0.25\\n")
        >>> read_metric_series(f)
        {'epoch': [(9, 0.0), (9, 0.0)], 'train/loss': [(9, 1.5)], 'val/x': [(9, 0.25)]}
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: metrics file not found")
    series: dict[str, list[tuple[int, float]]] = {}
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if "step" not in (reader.fieldnames or []):
            raise ValueError(f"{path}: no 'step' column (not a Lightning CSVLogger file?)")
        for row in reader:
            step = int(float(row["step"]))
            for name, cell in row.items():
                if name != "step" and cell not in (None, ""):
                    series.setdefault(name, []).append((step, float(cell)))
    return series


def _smooth(values: list[float], window: int) -> list[float]:
    """Trailing mean over ``window`` values (the logged train loss is a single noisy batch)."""
    out, acc = [], 0.0
    for i, v in enumerate(values):
        acc += v
        if i >= window:
            acc -= values[i - window]
        out.append(acc / min(i + 1, window))
    return out


def plot_learning_curve(
    metrics_csv: str | Path,
    out_png: str | Path,
    train_key: str = "train/loss",
    val_key: str = "val/patch/add_s@0.1d",
    title: str = "",
) -> Path:
    """Plot the training loss and a validation figure against the optimisation step into a PNG.

    Args:
        metrics_csv: Lightning CSVLogger file.
        out_png: output picture.
        train_key: the training series (left axis, log scale, raw and smoothed).
        val_key: the validation series (right axis; a recall in [0, 1] is shown in %).
        title: figure title.

    Returns:
        ``out_png``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = read_metric_series(metrics_csv)
    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=110)
    train = series.get(train_key, [])
    if train:
        steps, values = zip(*train)
        ax.plot(steps, values, color="tab:blue", alpha=0.25, lw=0.8)
        ax.plot(steps, _smooth(list(values), max(1, len(values) // 20)), color="tab:blue", lw=1.6, label=train_key)
        ax.set_yscale("log")
    ax.set_xlabel("optimisation step")
    ax.set_ylabel(train_key, color="tab:blue")
    val = [(s, v) for s, v in series.get(val_key, []) if not math.isnan(v)]
    if val:
        axv = ax.twinx()
        steps, values = zip(*val)
        percent = max(values) <= 1.0
        axv.plot(steps, [100 * v if percent else v for v in values], "o-", color="tab:red", lw=1.6, label=val_key)
        axv.set_ylabel(f"{val_key} (%)" if percent else val_key, color="tab:red")
        if percent:
            axv.set_ylim(0, 100)
    ax.set_title(title or f"{train_key} and {val_key}")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out_png)
