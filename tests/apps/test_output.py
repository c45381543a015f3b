"""Readable command output: each Lightning line once, a closing summary, colour bars on the sheet."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pppkit.reporting.pictures import SHEET_COLOUR_BARS, SHEET_COLUMNS, grid_figure


def test_lightning_lines_print_once_under_hydra(tmp_path):
    app = tmp_path / "app.py"
    app.write_text(
        textwrap.dedent(
            """
            import hydra
            import pppkit.apps.cli  # what the console scripts import first

            @hydra.main(version_base="1.3", config_path=None)
            def main(cfg):
                import lightning as L
                from pppkit.apps.summary import route_lightning_logs_to_root

                route_lightning_logs_to_root()
                L.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False)

            main()
            """
        )
    )
    proc = subprocess.run(
        [sys.executable, str(app), f"hydra.run.dir={tmp_path / 'run'}"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    printed = proc.stdout + proc.stderr
    assert printed.count("GPU available") == 1, printed
    # and the line is still in the job's log file
    assert "GPU available" in (tmp_path / "run" / "app.log").read_text()


def test_sheet_carries_colour_bars_for_its_scalar_maps():
    import matplotlib.pyplot as plt

    tiles = [[np.zeros((8, 8, 3), np.uint8)] * len(SHEET_COLUMNS)] * 2
    fig = grid_figure(tiles, SHEET_COLUMNS, colour_bars=SHEET_COLOUR_BARS)
    try:
        bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
        assert sorted(ax.get_xlabel() for ax in bars) == ["AOLP (rad)", "DOLP"]
        assert len(fig.axes) == 2 * len(SHEET_COLUMNS) + 2
        aolp = next(ax for ax in bars if ax.get_xlabel() == "AOLP (rad)")
        assert aolp.get_xlim() == (0.0, np.pi)
    finally:
        plt.close(fig)


@pytest.mark.slow
def test_train_and_eval_commands_end_with_a_summary_and_print_lightning_once(tmp_path):
    import re
    from pathlib import Path

    from lit_support import TINY, can_data

    DATA = can_data("smoke")

    train_args = [
        *TINY,
        *DATA,
        f"data.root={tmp_path / 'data'}",
        "trainer.max_steps=2",
        "trainer.check_val_every_n_epoch=1",
    ]
    runs = {}
    for name, code, args in (
        ("train", "from pppkit.apps.cli import train; train()", train_args),
        ("eval", "from pppkit.apps.cli import evaluate; evaluate()", None),
    ):
        if args is None:
            args = [f"ckpt={tmp_path / 'train' / 'checkpoints' / 'best.ckpt'}", "eval.overlays=0", "eval.sheet=0"]
        proc = subprocess.run(
            [sys.executable, "-c", code, *args, f"hydra.run.dir={tmp_path / name}"],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        runs[name] = proc
    train_out = runs["train"].stdout + runs["train"].stderr
    assert train_out.count("GPU available") == 0, train_out[-3000:]  # Lightning's device lines: only with verbose=true
    assert train_out.count("Total params") == 1, train_out[-3000:]  # the model summary, once
    for name, proc in runs.items():
        tail = proc.stdout[proc.stdout.index(f"pppkit-{name}") :]  # the summary closes the output
        assert re.search(r"patch\s+\d+\.\d %", tail) and re.search(r"ransac\s+\d+\.\d %", tail), tail
        report = Path(re.search(r"report: (\S+)", tail).group(1))
        assert report.is_file() and report.name == "report.md"
