"""pppkit.training: training any pose model with Lightning.

- :class:`PPPLitModule` — the LightningModule: a built pose model, the paper's loss, a
  configurable optimizer and schedule, validation with Patch-PnP and RANSAC-PnP;
- :func:`teacher_maps` and friends — the Patch-PnP teacher curriculum;
- :func:`build_optimizer` / :func:`build_scheduler` — optimizer and schedule from ``_target_`` configs;
- :func:`make_trainer` — the Lightning Trainer with best/last checkpoints, logger and callbacks;
- :class:`FiniteGuard` — stops training at a non-finite loss or gradient, naming the step and frames.
"""

from pppkit.training.finite import FiniteGuard, finite_guards
from pppkit.training.module import PPPLitModule, flatten_metrics, metric_summary
from pppkit.training.schedules import build_optimizer, build_scheduler
from pppkit.training.teacher import teacher_fraction, teacher_maps, teacher_samples
from pppkit.training.trainer import LOGGER_REQUIREMENTS, FinalCheckpoint, build_callbacks, build_logger, make_trainer

__all__ = [
    "LOGGER_REQUIREMENTS",
    "FinalCheckpoint",
    "FiniteGuard",
    "PPPLitModule",
    "build_callbacks",
    "build_logger",
    "build_optimizer",
    "build_scheduler",
    "finite_guards",
    "flatten_metrics",
    "make_trainer",
    "metric_summary",
    "teacher_fraction",
    "teacher_maps",
    "teacher_samples",
]
