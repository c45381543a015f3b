"""Evaluation says what it evaluates: the checkpoint records its training data (config + fingerprint), eval
uses it from any working directory, refuses unknown objects and changed datasets, and prints what it evaluates."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch
from lit_support import TINY, can_data, compose

from pppkit.apps.data import run_render
from pppkit.apps.evaluate import data_config_from_run, run_eval
from pppkit.apps.train import run_train
from pppkit.data import DatasetMismatchError, fingerprint_hash, load_fingerprint, load_split, select_objects
from pppkit.inference.checkpoint import load_checkpoint

DATA = [
    *can_data("prov", frames=6, scale=0.15, points=100),
    "data.root=rel_data",
]  # root relative: resolved against the training run's working directory
EVAL = ["eval.overlays=0", "eval.sheet=0"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 1-step run trained in one working directory (``train_cwd``) on a dataset under a relative root."""
    base = tmp_path_factory.mktemp("prov")
    (base / "train_cwd").mkdir()
    cwd = os.getcwd()
    os.chdir(base / "train_cwd")
    try:
        cfg = compose("train", [*TINY, *DATA, "trainer.max_steps=1", "eval_after_fit=false"])
        out = run_train(cfg, base / "train_cwd" / "run")
    finally:
        os.chdir(cwd)
    return base, out


def _test_rois(root):
    return len(load_split(root)["test"]["can"])


def test_the_checkpoint_records_the_training_data_as_plain_data(run):
    base, out = run
    ckpt = load_checkpoint(out.last_ckpt)  # torch.load(weights_only=True)
    record = ckpt["hyper_parameters"]["data"]
    root = base / "train_cwd" / "rel_data"
    assert record["config"]["root"] == str(root.resolve())  # absolute
    assert record["config"]["objects"] == ["can"] and record["config"]["camera"] == {"scale": 0.15}
    assert record["fingerprint"] == select_objects(load_fingerprint(root), ["can"])
    assert record["fingerprint"]["camera"]["width"] == round(612 * 0.15)
    assert f"root: {root.resolve()}" in (out.run_dir / "config.yaml").read_text()


def test_eval_from_another_directory_with_a_lone_checkpoint_evaluates_the_training_data(
    run, tmp_path, monkeypatch, capsys
):
    base, out = run
    lone = tmp_path / "elsewhere" / "model.ckpt"  # outside its run folder: no config.yaml beside it
    lone.parent.mkdir()
    lone.write_bytes(out.last_ckpt.read_bytes())
    monkeypatch.chdir(tmp_path)
    cfg = compose("eval", [f"ckpt={lone}", *EVAL])
    ev = run_eval(cfg, tmp_path / "eval", overrides=[f"ckpt={lone}", *EVAL])
    root = (base / "train_cwd" / "rel_data").resolve()
    assert not (tmp_path / "rel_data").exists() and not (tmp_path / "data_cache").exists()  # nothing rendered here
    assert ev.result.num_rois == _test_rois(root)
    fp = fingerprint_hash(select_objects(load_fingerprint(root), ["can"]))[:12]
    line = f"evaluating {root}, split test: {_test_rois(root)} ROIs of can (obj_id 3); dataset fingerprint {fp} (same as the training data)"
    assert line in capsys.readouterr().out
    info = ev.report["info"]
    assert (info["dataset"], info["objects"], info["fingerprint"], info["fingerprint_vs_training"]) == (
        str(root),
        "can",
        fp,
        "same",
    )


def test_eval_refuses_objects_the_model_does_not_know(run, tmp_path):
    _, out = run
    args = [f"ckpt={out.last_ckpt}", "data.objects=[cup]", *EVAL]
    with pytest.raises(
        ValueError, match=r"the model does not know cup \(obj_id 1\): it was trained on can \(obj_id 3\)"
    ):
        run_eval(compose("eval", args), tmp_path, overrides=args)


def test_eval_and_render_refuse_a_dataset_rendered_otherwise(run, tmp_path):
    _, out = run
    args = [f"ckpt={out.last_ckpt}", "data.render.config={bits:16}", *EVAL]
    with pytest.raises(DatasetMismatchError, match="scene.bits"):
        run_eval(compose("eval", args), tmp_path, overrides=args)
    root = load_checkpoint(out.last_ckpt)["hyper_parameters"]["data"]["config"]["root"]
    with pytest.raises(DatasetMismatchError, match=r"camera\.width.*data\.name.*data\.overwrite=true"):
        run_render(compose("render", [*DATA, f"data.root={root}", "data.camera={scale:0.1}"]))


def test_a_checkpoint_that_does_not_say_what_it_was_trained_on_needs_data(run, tmp_path):
    _, out = run
    ckpt = torch.load(out.last_ckpt, weights_only=True)
    ckpt["hyper_parameters"]["data"] = None  # as checkpoints were written before they recorded their data
    old = tmp_path / "checkpoints" / "old.ckpt"
    old.parent.mkdir()
    torch.save(ckpt, old)
    cfg = compose("eval", [f"ckpt={old}"])
    with pytest.raises(ValueError, match=r"old\.ckpt: the checkpoint does not record its training data.*data="):
        data_config_from_run(cfg, [f"ckpt={old}"])


@pytest.mark.slow  # a subprocess (imports torch, Lightning, Hydra): the in-process run_render above checks the same
def test_pppkit_render_exits_nonzero_on_a_changed_camera(run):
    base, out = run
    root = load_checkpoint(out.last_ckpt)["hyper_parameters"]["data"]["config"]["root"]
    before = (base / "train_cwd" / "rel_data" / "fingerprint.json").read_bytes()
    code = "import sys; sys.argv = ['pppkit-render'] + sys.argv[1:]; from pppkit.apps.cli import render; render()"
    args = [*DATA, f"data.root={root}", "data.camera={scale:0.2}", "hydra.run.dir=."]
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120, cwd=base)
    assert proc.returncode == 2, proc.stderr  # a user error: the message, no traceback
    err = proc.stderr
    assert err.startswith("pppkit-render: error: ") and "Traceback" not in err, err
    assert "camera.width" in err and "data.overwrite=true" in err, err
    assert (base / "train_cwd" / "rel_data" / "fingerprint.json").read_bytes() == before
