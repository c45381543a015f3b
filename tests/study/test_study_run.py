"""pppkit-study end to end on the tiny matrix (2 runs x 2 steps) through the joblib launcher (two
worker processes): a killed run resumes from its last checkpoint, a new one trains; a second call
(Hydra's basic launcher) skips both; the aggregate is rebuilt from the finished runs alone."""

from __future__ import annotations

import json
import sys

import pytest
import torch
from hydra import compose, initialize_config_module

from pppkit.apps.train import run_train
from pppkit.study import expand_study, train_overrides
from pppkit.study.resolvers import register_resolvers

register_resolvers()


def _study(monkeypatch, cwd, *args: str) -> None:
    """``pppkit-study <args>`` in this process, from ``cwd`` (data under cwd/data)."""
    from pppkit.study.cli import main

    monkeypatch.chdir(cwd)
    monkeypatch.setenv("PPPKIT_DATA_DIR", str(cwd / "data"))
    monkeypatch.setattr(sys, "argv", ["pppkit-study", *args])
    main()


def _kill_after_one_step(cwd, monkeypatch, name: str) -> None:
    """What a run killed after its first step leaves: checkpoints/last.ckpt at step 1, no test report, no run.json."""
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("PPPKIT_DATA_DIR", str(cwd / "data"))
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        study = compose("study", ["study=tiny"]).study
        run = next(r for r in expand_study(study) if r.name == name)
        cfg = compose("train", [*train_overrides(run, study, "demo", ["trainer.max_steps=1"]), "eval_after_fit=false"])
    run_train(cfg, cwd / "studies" / "tiny" / "demo" / "runs" / name)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("study")
    with pytest.MonkeyPatch.context() as mp:
        _kill_after_one_step(cwd, mp, "can-full-s0")
        _study(mp, cwd, "study=tiny", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")
        folder = cwd / "studies" / "tiny" / "demo"
        before = {p.parent.name: p.stat().st_mtime_ns for p in (folder / "runs").glob("*/run.json")}
        _study(mp, cwd, "study=tiny")  # everything finished: skipped
        after = {p.parent.name: p.stat().st_mtime_ns for p in (folder / "runs").glob("*/run.json")}
    return folder, before, after


def test_runs_finish_and_the_study_files_are_written(study):
    folder, _, _ = study
    for name in ("study.md", "study.json", "study.png", "curves.png"):
        assert (folder / name).is_file() and (folder / name).stat().st_size > 0, name
    summary = json.loads((folder / "study.json").read_text())
    assert summary["missing"] == [] and summary["steps"] == [2]
    for row in summary["runs"]:
        run = folder / "runs" / row["name"]
        report = json.loads((run / "eval" / "report.json").read_text())
        assert row["patch/add_s@0.1d"] == report["summary"]["patch"]["add_s@0.1d"]
        assert row["ransac/add_s@0.1d"] == report["summary"]["ransac"]["add_s@0.1d"]
        record = json.loads((run / "run.json").read_text())
        assert record["global_step"] == 2 and "best" in record["checkpoint_selected_by"]
        assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)["global_step"] == 2
        # the run trained what pppkit-train composes from its recorded overrides
        assert f"data.objects=[{row['object']}]" in record["train_overrides"]
        assert record["launcher"] == "joblib"
    assert "_target_: pppkit.models.MeanImage" in (folder / "runs" / "can-rgb-s0" / "config.yaml").read_text()
    assert "_target_: pppkit.models.PriorFusion" in (folder / "runs" / "can-full-s0" / "config.yaml").read_text()


def test_the_killed_run_resumed_from_its_last_checkpoint(study):
    folder, _, _ = study
    killed = json.loads((folder / "runs" / "can-full-s0" / "run.json").read_text())
    fresh = json.loads((folder / "runs" / "can-rgb-s0" / "run.json").read_text())
    assert killed["resumed"] is True and fresh["resumed"] is False
    segments = json.loads((folder / "runs" / "can-full-s0" / "timing.json").read_text())
    assert [(s["start_step"], s["end_step"]) for s in segments] == [(1, 2)]  # step 1 came from last.ckpt
    assert [
        (s["start_step"], s["end_step"])
        for s in json.loads((folder / "runs" / "can-rgb-s0" / "timing.json").read_text())
    ] == [(0, 2)]
    assert killed["timing"]["steps"] == 1 and fresh["timing"]["steps"] == 2 and fresh["timing"]["samples"] >= 2


def test_finished_runs_are_skipped(study):
    folder, before, after = study
    assert set(before) == {"can-rgb-s0", "can-full-s0"} and after == before  # run.json not rewritten
    assert (
        "hydra/launcher: basic" in (folder / "runs" / "can-rgb-s0" / ".hydra" / "hydra.yaml").read_text()
    )  # the second call's


def test_aggregate_only_marks_missing_runs(study, monkeypatch):
    folder, _, _ = study
    _study(monkeypatch, folder.parents[2], "study=tiny", "study.seeds=[0,1]", "aggregate_only=true")
    md = (folder / "study.md").read_text()
    assert "**missing: can-rgb-s1, can-full-s1**" in md and "| can | rgb | 1/2 |" in md
    assert not (folder / "runs" / "can-rgb-s1").exists()  # nothing trained
