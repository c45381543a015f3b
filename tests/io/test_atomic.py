"""atomic_path: concurrent writers of one file never break each other, and a failed write leaves no trace."""

from __future__ import annotations

import json
import threading

import pytest

from pppkit.data.layout import write_json_atomic
from pppkit.io import atomic_path


def test_concurrent_writers_of_one_file_all_succeed_and_leave_a_whole_file(tmp_path):
    target = tmp_path / "scene_gt.json"
    errors: list[BaseException] = []

    def write(k: int) -> None:
        try:
            for i in range(40):
                write_json_atomic(target, {"writer": k, "i": i, "pad": "x" * 2000})
        except BaseException as err:  # noqa: BLE001 - collected and asserted below
            errors.append(err)

    threads = [threading.Thread(target=write, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors[:3]  # a fixed temporary name fails here (one writer renames the other's file)
    assert json.loads(target.read_text())["i"] == 39
    assert [p.name for p in tmp_path.iterdir()] == ["scene_gt.json"]


def test_a_failed_write_leaves_the_target_and_no_temporary_file(tmp_path):
    target = tmp_path / "a.json"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="disk full"), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_stale_temporaries_of_dead_writers_are_removed_and_live_ones_kept(tmp_path):
    import os
    import subprocess
    import sys

    from pppkit.io import remove_stale_temporaries

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(dead.stdout)  # that process has exited
    stale = tmp_path / f".000001_0.png.{dead_pid}-0123456789ab.tmp.png"
    live = tmp_path / f".scene_gt.json.{os.getpid()}-0123456789ab.tmp"
    other = tmp_path / ".notes.tmp"  # not one of atomic_path's names
    for p in (stale, live, other):
        p.write_text("x")
    assert remove_stale_temporaries(tmp_path) == [stale]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, other.name])
