"""A real ``pppkit-render`` killed (SIGKILL, worker processes included) in the middle of writing resumes to
a dataset byte-identical to an uninterrupted render."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from pppkit.data import DEFAULT_CAMERA, write_dataset

FRAMES = 12
SCALE = 0.4  # 245 x 205: a frame takes long enough that the kill lands while frames are being written
ARGS = [
    "data.objects=[cup]",
    f"data.camera={{scale:{SCALE}}}",
    f"data.render.num_frames={FRAMES}",
    "data.render.workers=2",
    "data.render.seed=4",
]


def _files(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _kill_while_writing(root, timeout=240.0):
    """Start pppkit-render into ``root``, SIGKILL its process group once frames are being written; return
    (finished records at the kill, whether a temporary file existed at the kill)."""
    code = "import sys; sys.argv = ['pppkit-render'] + sys.argv[1:]; from pppkit.apps.cli import render; render()"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *ARGS, f"data.root={root}", f"hydra.run.dir={root.parent / 'hydra'}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own group: the workers too
    )
    records = root / "cup" / ".frames"
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            done = len(list(records.glob("*.json"))) if records.is_dir() else 0
            temporaries = list((root / "cup").glob("*/.*.tmp*")) if done else []
            if done >= 2 and (temporaries or done >= FRAMES // 2):
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=30)
                return done, bool(temporaries)
            time.sleep(0.002)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    pytest.fail(f"pppkit-render finished or stalled before it could be killed (rc {proc.returncode})")


@pytest.mark.slow  # a subprocess rendering 245 x 205 frames, then two renders in-process: ~1 min on 2 cores
def test_killed_render_resumes_byte_identical(tmp_path):
    killed = tmp_path / "killed" / "sim"
    done, _ = _kill_while_writing(killed)
    assert 2 <= done < FRAMES and not (killed / "cup" / "scene_gt.json").exists()  # interrupted mid-run
    camera = DEFAULT_CAMERA.scaled(SCALE)
    resumed = write_dataset(killed, ["cup"], num_frames=FRAMES, seed=4, workers=0, camera=camera, progress=False)
    assert resumed["skipped"] >= done - 2 and resumed["rendered"] + resumed["skipped"] == FRAMES
    straight = tmp_path / "straight" / "sim"
    write_dataset(straight, ["cup"], num_frames=FRAMES, seed=4, workers=0, camera=camera, progress=False)
    a, b = _files(killed), _files(straight)
    assert sorted(a) == sorted(b)  # no temporary file, no duplicate left behind
    for name in a:
        assert a[name] == b[name], name
