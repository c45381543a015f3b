"""``make demo``'s code path (``pppkit.apps.demo.run_demo``) at a tiny size: render → untrained eval → train → eval → summary."""

from __future__ import annotations

import json

import pytest
import torch

from pppkit.apps.demo import run_demo

TINY_DEMO = [
    "data.name=demotiny",
    "data.render.num_frames=24",
    "data.render.workers=1",
    "data.camera={scale:0.25}",
    "data.val_fraction=0.2",
    "data.batch_size=4",
    "model/size=tiny",
    "model_size.encoder_width=8",
    "trainer.val_check_interval=2",
    "teacher.steps=2",
    "eval.overlays=1",
    "eval.sheet=1",
]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    out = root / "out"
    threads = torch.get_num_threads()
    try:
        # run_demo sets torch's thread count for the process; later tests compare results across processes
        summary = run_demo(out, [f"data.root={root / 'data'}", *TINY_DEMO], steps=3, threads=1)
    finally:
        torch.set_num_threads(threads)
    return out, summary


def test_demo_writes_its_summary_and_pictures(demo):
    out, summary = demo
    md = (out / "demo.md").read_text()
    assert "| Patch-PnP | untrained |" in md and "| RANSAC-PnP | trained |" in md
    # the recipe is stated as trained: the demo's loss weights and Patch-PnP gradient factor
    assert "'w_rot': 3.0" in md and "gradient into the maps x0.333" in md
    assert "on the 'val' split" in md
    assert json.loads((out / "demo.json").read_text()).keys() == summary.keys()
    assert (out / "learning_curve.png").stat().st_size > 0
    assert (out / "train" / "eval" / "report.json").is_file() and (out / "untrained" / "report.json").is_file()


def test_demo_trains_the_requested_steps_from_the_untrained_initialisation(demo):
    out, _ = demo
    train = json.loads((out / "train" / "eval" / "report.json").read_text())
    untrained = json.loads((out / "untrained" / "report.json").read_text())
    assert train["info"]["split"] == untrained["info"]["split"] == "test"
    assert train["summary"]["patch"] != untrained["summary"]["patch"]
