"""Where a run of a study stands on disk: finished (skip it), interrupted (resume it) or new."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Any

__all__ = ["RUN_RECORD", "RunState", "last_checkpoint", "read_run_record", "run_state"]

#: The run's final record, written after its test report: its presence means the run is finished.
RUN_RECORD = "run.json"


class RunState(StrEnum):
    """State of a run folder."""

    NEW = "new"  #: nothing to resume from
    INTERRUPTED = "interrupted"  #: a ``checkpoints/last.ckpt`` and no final record: resume from it
    FINISHED = "finished"  #: ``run.json`` exists: skip


def last_checkpoint(run_dir: str | Path) -> Path:
    """``<run_dir>/checkpoints/last.ckpt`` (rewritten at every epoch end and when training stops)."""
    return Path(run_dir) / "checkpoints" / "last.ckpt"


def run_state(run_dir: str | Path) -> RunState:
    """The state of a run folder (:class:`RunState`).

    Example:
        >>> import tempfile
        >>> run_state(tempfile.mkdtemp()).value
        'new'
    """
    run_dir = Path(run_dir)
    if (run_dir / RUN_RECORD).is_file():
        return RunState.FINISHED
    if last_checkpoint(run_dir).is_file():
        return RunState.INTERRUPTED
    return RunState.NEW


def read_run_record(run_dir: str | Path) -> dict[str, Any] | None:
    """The run's ``run.json`` (None when the run has not finished)."""
    path = Path(run_dir) / RUN_RECORD
    if not path.is_file():
        return None
    return json.loads(path.read_text(encoding="utf-8"))
