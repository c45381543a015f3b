"""The few lines ``pppkit-train`` and ``pppkit-eval`` print when they finish."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pppkit.apps.train import TrainOutcome
    from pppkit.reporting.evaluation import EvalOutcome

__all__ = ["emit_summary", "eval_summary", "figure", "route_lightning_logs_to_root", "train_summary"]


def _headline(outcome: EvalOutcome) -> list[str]:
    """One line per solver: mean ADD(-S) recall at 0.1 d, then the report's path."""
    report = outcome.report
    n = report["info"].get("num_rois")
    lines = [f"  {report['info'].get('split', 'test')} split, {n} ROIs: mean ADD(-S)@0.1d"]
    for method, figures in report["summary"].items():
        if method in ("normals", "masks"):  # not solvers
            continue
        value = figures.get("add_s@0.1d")
        shown = "n/a" if value is None else f"{100.0 * value:.1f} %"
        lines.append(f"    {method:<8} {shown}")
    lines.append(f"  report: {outcome.files.get('report_md', '(not written)')}")
    return lines


def eval_summary(outcome: EvalOutcome) -> str:
    """Summary of an evaluation: the headline figure per solver and the report path.

    Example:
        >>> from types import SimpleNamespace
        >>> report = {"info": {"split": "test", "num_rois": 40}, "summary": {"patch": {"add_s@0.1d": 0.925}, "ransac": {"add_s@0.1d": None}, "normals": {}, "masks": {}}}
        >>> print(eval_summary(SimpleNamespace(report=report, files={"report_md": "eval/report.md"})))
        pppkit-eval done
          test split, 40 ROIs: mean ADD(-S)@0.1d
            patch    92.5 %
            ransac   n/a
          report: eval/report.md
    """
    return "\n".join(["pppkit-eval done", *_headline(outcome)])


def figure(key: str, value: float) -> str:
    """A logged figure with its unit: recalls (``add_s@``, ``mssd``, ``mspd``, ``iou``) in %, the rest as logged.

    Example:
        >>> figure("val/patch/add_s@0.1d", 0.42), figure("val/loss", 1.23456)
        ('42.0 %', '1.2346')
    """
    name = key.rsplit("/", 1)[-1]
    if name.startswith(("add_s@", "mssd", "mspd", "iou")) or name.startswith("acc"):
        return f"{100.0 * value:.1f} %"
    return f"{value:.4f}"


def emit_summary(text: str) -> None:
    """Print a command's final summary and write it to the run's log file too (Hydra's job log, when there is one)."""
    print(text)
    record = logging.LogRecord("pppkit", logging.INFO, __file__, 0, text, None, None)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            handler.handle(record)


def train_summary(outcome: TrainOutcome) -> str:
    """Summary of a training run: steps, the checkpoint chosen, and the test evaluation's headline (if run)."""
    lines = [f"pppkit-train done: {outcome.global_step} steps, run directory {outcome.run_dir}"]
    if outcome.best_ckpt is not None:
        monitor = getattr(outcome, "monitor", None) or "validation"
        score = "" if outcome.best_score is None else f" ({monitor} {figure(monitor, outcome.best_score)})"
        lines.append(f"  best checkpoint: {outcome.best_ckpt}{score}")
    elif outcome.last_ckpt is not None:
        lines.append(f"  last checkpoint: {outcome.last_ckpt}")
    if outcome.eval is not None:
        lines += _headline(outcome.eval)
    else:
        lines.append("  no test evaluation (eval_after_fit=false or no checkpoint)")
    return "\n".join(lines)


def route_lightning_logs_to_root() -> None:
    """Print each Lightning log line once under Hydra.

    Lightning gives its ``lightning`` logger a console handler of its own and lets records
    propagate to the root logger too; Hydra's job logging gives the root logger a console and
    a file handler, so every Lightning INFO line (and the model summary) came out twice. Where
    the root logger has handlers, Lightning's own console handler is removed: the lines then
    appear once on the console and also land in the job's log file.
    """
    if not logging.getLogger().handlers:
        return
    lightning_logger = logging.getLogger("lightning")
    for handler in list(lightning_logger.handlers):
        if type(handler) is logging.StreamHandler:
            lightning_logger.removeHandler(handler)
