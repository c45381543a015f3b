"""A multirun of pppkit-train writes a table across its jobs into the sweep folder."""

from __future__ import annotations

import json

from lit_support import compose
from omegaconf import OmegaConf

from pppkit.apps.sweep import SweepTable, write_sweep_table


def _job(sweep, num, overrides, patch=None, ransac=None, rois=12):
    job = sweep / str(num)  # num: a job number (pppkit-train) or a path like runs/<name> (pppkit-study)
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    if patch is not None:
        (job / "eval").mkdir()
        summary = {"patch": {"add_s@0.1d": patch}, "ransac": {"add_s@0.1d": ransac}, "normals": {}, "masks": {}}
        (job / "eval" / "report.json").write_text(json.dumps({"info": {"num_rois": rois}, "summary": summary}))


def test_the_sweep_table_has_one_row_per_job_with_named_figures(tmp_path):
    _job(tmp_path, 0, ["model=rgb"], patch=0.25, ransac=0.125)
    _job(tmp_path, 1, ["model=pppnet"], patch=0.5, ransac=None)
    _job(tmp_path, 10, ["model=concat"])  # failed: no report
    text = write_sweep_table(tmp_path).read_text()
    assert "| job | overrides | test ROIs | patch ADD(-S)@0.1d (%) | ransac ADD(-S)@0.1d (%) |" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and "job |" not in line]
    assert rows == [
        "| 0 | `model=rgb` | 12 | 25.0 | 12.5 |",
        "| 1 | `model=pppnet` | 12 | 50.0 | n/a |",
        "| 10 | `model=concat` | no report (failed, or eval_after_fit=false) |  |  |",
    ]


def test_train_registers_the_callback_and_it_writes_into_the_sweep_dir(tmp_path, capsys):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    with initialize_config_module("pppkit.conf", version_base="1.3"):
        cfg = hydra_compose("train", return_hydra_config=True)
    assert cfg.hydra.callbacks.sweep_table._target_ == "pppkit.apps.sweep.SweepTable"
    _job(tmp_path, 0, ["seed=1"], patch=0.75, ransac=0.5)
    SweepTable().on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)}}}))
    assert "| 0 | `seed=1` | 12 | 75.0 | 50.0 |" in (tmp_path / "summary.md").read_text()
    assert str(tmp_path / "summary.md") in capsys.readouterr().out
    assert compose("train", []).seed == 0  # the job config is unchanged by the hydra callback


def test_a_studys_jobs_in_their_runs_folder_are_found(tmp_path):
    """pppkit-study's jobs live in runs/<name>/ (its hydra.sweep.subdir); the study folder's own .hydra is no job."""
    _job(tmp_path, "runs/fork-base-s0", ["run=fork-base-s0"], patch=0.297, ransac=0.108)
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "overrides.yaml").write_text("- aggregate_only=true\n")
    text = write_sweep_table(tmp_path).read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and "job |" not in line]
    assert rows == ["| fork-base-s0 | `run=fork-base-s0` | 12 | 29.7 | 10.8 |"]
