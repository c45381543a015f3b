"""A pose model that is not part of pppkit, trained, evaluated, exported and served by pppkit's own tools.

``examples/own_model`` (a module and a yaml outside the package) is put on the path as a user
would: ``pppkit-train`` trains it for a few steps at the tiny size with ``data.roi.padding=1.25``,
``pppkit-eval`` evaluates both solvers on the same predictions, ``pppkit-export`` writes an ONNX
file that onnxruntime runs like eager PyTorch, and the ``Predictor`` serves it, cutting the ROI the
test dataset cuts. Loading trusts the user's module only when asked to.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from lit_support import TINY, can_data, compose

from pppkit.apps.data import build_datamodule
from pppkit.apps.train import run_train
from pppkit.config import UntrustedTargetError
from pppkit.inference import Predictor, image_to_quad, load_checkpoint

EXAMPLE = Path(__file__).parents[2] / "examples" / "own_model"
DATA = can_data("own", frames=6)
USER = [f"hydra.searchpath=[file://{EXAMPLE / 'conf'}]", "model=polarnet"]


def _cli(entry: str, args: list[str], cwd: Path) -> str:
    """Run a pppkit entry point in a fresh process with the example on PYTHONPATH (as a user's shell has it)."""
    code = f"import sys; sys.argv = ['pppkit-{entry}'] + sys.argv[1:]; from pppkit.apps.cli import {entry}; {entry}()"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLE), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=280
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("own")
    data = [*DATA, f"data.root={root / 'data'}", "data.roi.padding=1.25"]
    run = root / "train"
    args = [*USER, *TINY, *data, "trainer.max_steps=2", "trainer.check_val_every_n_epoch=1", "eval_after_fit=false"]
    _cli("train", [*args, f"hydra.run.dir={run}"], root)
    return root, run / "checkpoints" / "last.ckpt"


def test_the_checkpoint_stores_the_user_model_and_its_roi(trained):
    _, ckpt = trained
    hp = load_checkpoint(ckpt)["hyper_parameters"]
    assert hp["model"] == {
        "_target_": "polarnet.PolarNet",
        "in_size": 64,
        "out_size": 16,
        "width": 16,
        "decoder_width": 32,
    }
    assert hp["roi"]["padding"] == 1.25


def test_eval_and_export_of_the_user_model(trained):
    root, ckpt = trained
    _cli("evaluate", [f"ckpt={ckpt}", "trust=[polarnet]", f"hydra.run.dir={root / 'eval'}"], root)
    report = json.loads((root / "eval" / "report.json").read_text())
    assert {"patch", "ransac"} <= set(report["summary"])  # learned and classical PnP on the same predictions
    assert report["info"]["num_rois"] > 0
    out = _cli(
        "export", [f"ckpt={ckpt}", "trust=[polarnet]", "formats=[onnx]", f"hydra.run.dir={root / 'export'}"], root
    )
    summary = json.loads(out.strip().splitlines()[-1])
    assert Path(summary["files"]["onnx"]).is_file()
    diffs = summary["max_abs_diff"]["onnx"]
    assert set(diffs) == {"mask_logits", "normals", "nocs", "rot6d", "R_allo", "site", "R", "t"}
    assert max(diffs.values()) < 1e-3, diffs  # onnxruntime runs what eager PyTorch runs


def test_the_predictor_serves_it_with_the_test_datasets_roi(trained, monkeypatch):
    _, ckpt = trained
    monkeypatch.syspath_prepend(str(EXAMPLE))
    with pytest.raises(UntrustedTargetError, match=r"polarnet\.PolarNet.*trust=\['polarnet'\]"):
        Predictor(ckpt)  # the checkpoint names a callable outside pppkit: refused unless trusted
    predictor = Predictor(ckpt, trust=["polarnet"])
    assert predictor.roi.padding == 1.25 and type(predictor.net).__name__ == "PolarNet"
    record = load_checkpoint(ckpt)["hyper_parameters"]["data"]["config"]
    dm = build_datamodule(record, 0)
    dm.setup("test")
    ds = dm.datasets["test"]
    frame, sample, full = ds.frames[0], ds[0], ds.load_frame(0)
    batch = predictor.make_batch(image_to_quad(full["quad"]), frame["K"], [frame["bbox"]], [frame["obj_id"]])
    torch.testing.assert_close(batch["K_roi"][0], sample["K_roi"], rtol=0, atol=1e-4)  # the same crop
    torch.testing.assert_close(batch["quad"][0], sample["quad"], rtol=0, atol=1e-5)
    pred = predictor(full["quad"], frame["K"], [frame["bbox"]], [frame["obj_id"]])
    assert pred.poses["patch"].R.shape == (1, 3, 3) and "ransac" in pred.poses


def test_one_ppp_net_block_swapped_by_an_override(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE))
    swap = ["model.branches.physical.encoder._target_=polarnet.TinyEncoder", "~model.branches.physical.encoder.depth"]
    data = [*DATA, f"data.root={tmp_path / 'data'}"]
    cfg = compose("train", [*TINY, *data, *swap, "trainer.max_steps=2", "eval_after_fit=false"])
    out = run_train(cfg, tmp_path / "train")
    assert out.global_step == 2
    hp = load_checkpoint(out.last_ckpt)["hyper_parameters"]
    assert hp["model"]["branches"]["physical"]["encoder"]["_target_"] == "polarnet.TinyEncoder"
    assert hp["model"]["branches"]["polar"]["encoder"]["_target_"] == "pppkit.models.ResNetEncoder"
