"""pppkit-annotate: the Hydra app writes the maps from meshes and poses (refusals: tests/data/test_annotate.py)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

from pppkit.data import write_dataset
from pppkit.sim import DEFAULT_CAMERA


def _annotate(args, cwd):
    code = "import sys; sys.argv = ['pppkit-annotate'] + sys.argv[1:]; from pppkit.apps.annotate import annotate; annotate()"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=cwd, capture_output=True, text=True, timeout=120, env=env
    )


def test_cli_annotates_a_dataset(tmp_path):
    root = tmp_path / "sim"
    write_dataset(root, ["can"], num_frames=2, camera=DEFAULT_CAMERA.scaled(0.1), progress=False)
    shutil.rmtree(root / "can" / "mask_visib")
    done = _annotate([f"root={root}", "progress=false", "overwrite=true", "use_depth=true"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert (summary["annotated"], summary["instances"]) == (2, 2)
    assert sorted(p.name for p in (root / "can" / "mask_visib").iterdir()) == ["000000.png", "000001.png"]
