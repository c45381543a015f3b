"""A timed-out test takes its child processes down, and pytest exits (tests/conftest.py, timeout_method=signal)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

HUNG = """
import multiprocessing
import time


def test_hangs_with_a_child(tmp_path_factory):
    child = multiprocessing.get_context("spawn").Process(target=time.sleep, args=(600,))
    child.start()
    (PID_FILE).write_text(str(child.pid))
    time.sleep(600)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/status").read_text().find("State:\tZ") < 0


def test_a_timed_out_test_takes_its_children_down_and_pytest_exits(tmp_path):
    suite = tmp_path / "suite"
    suite.mkdir()
    (suite / "conftest.py").write_text((Path(__file__).parent / "conftest.py").read_text())
    pid_file = tmp_path / "child.pid"
    (suite / "test_hung.py").write_text(HUNG.replace("(PID_FILE)", f"__import__('pathlib').Path({str(pid_file)!r})"))
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--timeout=5", "--timeout-method=signal",
         "-o", "addopts=", str(suite)],
        cwd=suite, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 1 and "Timeout" in proc.stdout, proc.stdout[-2000:]
    pid = int(pid_file.read_text())
    assert not _alive(pid)
