"""Hydra entry points: configs found from any working directory, user config dirs via the search path."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(entry: str, args: list[str], cwd) -> str:
    code = f"import sys; sys.argv = ['pppkit-{entry}'] + sys.argv[1:]; from pppkit.apps.cli import {entry}; {entry}()"
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


@pytest.mark.parametrize(
    ("entry", "args", "expected"),
    [
        (
            "train",
            ["experiment=ablation_rgb", "model/size=cpu"],
            ["_target_: pppkit.models.MeanImage", "encoder_depth: 18", "in_size: 128", "max_epochs: 200"],
        ),
        (
            "train",
            ["experiment=demo"],
            ["in_size: 64", "lr: 0.002", "objects:\n  - teapot", "_target_: torch.optim.AdamW"],
        ),
        (
            "evaluate",
            ["ckpt=some.ckpt", "data=layout", "data.root=/data/x"],
            ["ckpt: some.ckpt", "root: /data/x", "primary: patch"],
        ),
        ("render", ["data.objects=[cup,can]"], ["- cup\n  - can", "num_frames: 1000"]),
    ],
)
def test_entry_points_compose_from_any_directory(entry, args, expected, tmp_path):
    out = _run(entry, [*args, "--cfg", "job"], tmp_path)  # tmp cwd: configs come from the package
    for text in expected:
        assert text in out, out


def test_user_config_dir_on_the_search_path(tmp_path):
    (tmp_path / "conf" / "model").mkdir(parents=True)
    (tmp_path / "conf" / "model" / "wide.yaml").write_text(
        "defaults:\n  - pppnet\n  - _self_\ndecoder:\n  width: 384\n"
    )
    out = _run("train", ["model=wide", f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "--cfg", "job"], tmp_path)
    assert "width: 384" in out and "_target_: pppkit.models.PriorFusion" in out and "encoder_depth: 34" in out
