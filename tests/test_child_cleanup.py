"""A timed-out test takes its child processes down, and pytest exits (tests/conftest.py, timeout_method=signal)."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import spawn_entry
from joblib.externals.loky.backend.process import LokyProcess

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


def _ignore_sigterm_and_sleep(rank: int) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    time.sleep(600)


def _stop_children():
    """The suite's conftest.stop_children (test modules import by path: conftest has no module name)."""
    spec = importlib.util.spec_from_file_location("_suite_conftest", Path(__file__).parent / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.stop_children


def test_a_loky_worker_deaf_to_sigterm_is_killed():
    """joblib's loky workers (the study's parallel launcher) have a Popen without kill(): stop_children kills by pid."""
    stop_children = _stop_children()
    child = LokyProcess(target=spawn_entry.run, args=(0, __file__, "_ignore_sigterm_and_sleep"))
    child.start()
    time.sleep(1.0)  # let it install its handler
    assert child.pid in stop_children(grace=1.0)
    assert not _alive(child.pid)
