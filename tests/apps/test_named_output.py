"""Printed figures name their metric and unit; no empty progress bars; the final summary reaches the log file."""

from __future__ import annotations

import logging
from pathlib import Path
from types import SimpleNamespace

from pppkit.apps.summary import emit_summary, figure, train_summary
from pppkit.data import DEFAULT_CAMERA, write_dataset


def test_the_best_checkpoint_line_names_the_metric_and_unit():
    outcome = SimpleNamespace(
        run_dir=Path("run"), best_ckpt=Path("run/best.ckpt"), last_ckpt=None, best_score=0.42, global_step=40,
        eval=None, monitor="val/patch/add_s@0.1d",
    )  # fmt: skip
    text = train_summary(outcome)
    assert "best checkpoint: run/best.ckpt (val/patch/add_s@0.1d 42.0 %)" in text
    assert "validation 0." not in text


def test_figures_carry_their_units():
    assert figure("val/ransac/add_s@0.1d", 0.0) == "0.0 %"
    assert figure("val/mask/iou", 0.5) == "50.0 %"
    assert figure("val/loss", 2.5) == "2.5000"


def test_the_summary_reaches_the_run_log_file(tmp_path, capsys):
    log = tmp_path / "train.log"
    handler = logging.FileHandler(log)
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        emit_summary("pppkit-train done: 2 steps")
    finally:
        root.removeHandler(handler)
        handler.close()
    assert capsys.readouterr().out == "pppkit-train done: 2 steps\n"
    assert "pppkit-train done: 2 steps" in log.read_text()


def test_a_finished_dataset_shows_no_empty_render_bar(tmp_path, capsys):
    kwargs = dict(num_frames=2, camera=DEFAULT_CAMERA.scaled(0.1), progress=True)
    write_dataset(tmp_path, ["can"], **kwargs)
    assert "render" in capsys.readouterr().err  # the first call renders, with its bar
    write_dataset(tmp_path, ["can"], **kwargs)
    assert "render" not in capsys.readouterr().err  # nothing left to render: no "render: 0frame"
