"""Test support shared across the suite.

``tests/support`` is importable by module name: ddp_spawn children unpickle classes of the support
modules, so they must be importable by name (spawn passes sys.path on). And every test: no child
process outlives it (a timed-out DDP or render test takes its workers down).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "support"))


def stop_children(grace: float = 2.0) -> list[int]:
    """Terminate, then kill, this process's live multiprocessing children; their pids."""
    children = multiprocessing.active_children()
    for child in children:
        child.terminate()
    for child in children:
        child.join(grace)
        if child.is_alive():
            # by pid: a loky worker's Popen has no kill() (AttributeError at teardown)
            with contextlib.suppress(ProcessLookupError):
                os.kill(child.pid, signal.SIGKILL)
            child.join(grace)
    return [c.pid for c in children]


@pytest.fixture(autouse=True)
def _no_child_outlives_its_test():
    yield
    stop_children()
