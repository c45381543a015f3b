"""End to end on real rendered data: render → train a few steps → eval writes report, BOP CSVs, pictures;
eval is deterministic; the Predictor gives the poses eval gives."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from lit_support import TINY, can_data, compose

from pppkit.apps.data import build_datamodule
from pppkit.apps.evaluate import run_eval
from pppkit.apps.train import run_train
from pppkit.config import plain
from pppkit.data import load_split
from pppkit.inference.predictor import Predictor
from pppkit.io import read_bop_results
from pppkit.polar import demosaic

DATA = can_data("smoke")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("smoke")
    data = [*DATA, f"data.root={root / 'data'}"]
    # the documented end-to-end check (experiment=smoke), with fewer frames and steps
    smoke = ["experiment=smoke", "data.render.num_frames=8", "data.batch_size=2", f"data.root={root / 'data'}"]
    cfg = compose("train", [*TINY, *smoke, "trainer.max_steps=2", "trainer.val_check_interval=2", "optim.lr=1e-3"])
    assert plain(cfg.data) == plain(compose("train", [*TINY, *data]).data)  # what the eval tests below compose
    out = run_train(cfg, root / "train")
    return root, data, out


def test_the_smoke_preset_is_a_short_end_to_end_run():
    cfg = compose("train", ["experiment=smoke"])
    assert cfg.model.in_size == 64 and cfg.trainer.max_steps == 40 and cfg.data.render.num_frames == 24
    assert list(cfg.pnp.methods) == ["patch", "ransac"] and cfg.eval_after_fit


def test_train_then_eval_writes_every_file(trained):
    root, _, out = trained
    assert out.global_step == 2 and out.best_ckpt.is_file() and out.last_ckpt.is_file()
    ev = out.eval
    for key in ("report_md", "report_json", "bop_patch", "bop_ransac", "overlays", "sheet"):
        assert ev.files[key].is_file() and ev.files[key].stat().st_size > 0, key
    # names the BOP toolkit parses back (tests/io/test_results.py holds its rule)
    assert (ev.files["bop_patch"].name, ev.files["bop_ransac"].name) == (
        "pppnet-patch_smoke-test.csv",
        "pppnet-ransac_smoke-test.csv",
    )
    report = json.loads(ev.files["report_json"].read_text())
    assert report["info"]["num_rois"] == _test_frames(root)  # every test frame of the 8, none of the val ones
    for m in ("patch", "ransac"):
        assert set(report["summary"][m]) >= {"add_s@0.02d", "add_s@0.05d", "add_s@0.1d", "re_median", "te_median"}
    assert set(report["timing_ms_per_roi"]) == {"network", "patch", "ransac"}
    md = ev.files["report_md"].read_text()
    assert "Patch-PnP 0.1d" in md and "RANSAC-PnP 0.1d" in md and "Normal errors" in md
    # the BOP CSV holds exactly the successful estimates, t converted back to metres
    poses = ev.result.poses["patch"]
    rows = read_bop_results(ev.files["bop_patch"])
    assert len(rows) == int(poses["success"].sum())
    ok = np.flatnonzero(poses["success"])
    for row, i in zip(rows, ok):
        assert (row["scene_id"], row["im_id"], row["obj_id"]) == (
            poses["scene_id"][i],
            poses["im_id"][i],
            poses["obj_id"][i],
        )
        np.testing.assert_allclose(row["R"], poses["R"][i], atol=1e-6)
        np.testing.assert_allclose(row["t"], poses["t"][i], atol=1e-6)


def _test_frames(root) -> int:
    """Test frames of the smoke dataset (each frame's split is a hash of seed, object and id)."""
    split = load_split(root / "data")
    assert not set(split["test"]["can"]) & set(split["val"]["can"])
    return len(split["test"]["can"])


def _without_times(metrics):
    """The metrics dict without wall-clock figures (they differ run to run by nature)."""
    if isinstance(metrics, dict):
        return {k: _without_times(v) for k, v in metrics.items() if k != "time_ms"}
    return metrics


def _assert_same_figures(a, b, path="metrics"):
    """Equal figures across processes: the keys exactly, numbers to 1e-5 relative (another process may sum a
    convolution in another order: the last bits of a float differ, the figures do not)."""
    if isinstance(a, dict):
        assert set(a) == set(b), (path, sorted(set(a) ^ set(b)))
        for k in a:
            _assert_same_figures(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, float) and isinstance(b, float):
        assert b == pytest.approx(a, rel=1e-5, abs=1e-9, nan_ok=True), path
    else:
        assert a == b, path


def test_eval_on_a_checkpoint_is_deterministic(trained):
    root, data, out = trained
    cfg = compose("eval", [*data, f"ckpt={out.best_ckpt}", "eval.overlays=0", "eval.sheet=0", "data.num_workers=0"])
    a = run_eval(cfg, root / "eval_a")
    b = run_eval(cfg, root / "eval_b")
    assert _without_times(a.report["metrics"]) == _without_times(b.report["metrics"])
    for m in ("patch", "ransac"):
        for k, v in a.result.poses[m].items():
            np.testing.assert_array_equal(v, b.result.poses[m][k])
    # and it measures what the evaluation after training measured
    assert _without_times(a.report["metrics"]) == _without_times(out.eval.report["metrics"]), (
        a.report["info"],
        out.eval.report["info"],
    )


def test_predictor_gives_the_poses_of_eval(trained):
    root, data, out = trained
    # batch 1, as the Predictor runs one image at a time here: the network output is then bit-for-bit
    # the same, which RANSAC needs (on a 2-step model's noisy NOCS a 1e-7 change can flip its inliers)
    cfg = compose("eval", [*data, f"ckpt={out.best_ckpt}", "data.batch_size=1", "eval.overlays=0", "eval.sheet=0"])
    ev = run_eval(cfg, root / "eval_batch1")
    predictor = Predictor(out.best_ckpt)
    dm = build_datamodule(cfg.data, 0)
    dm.setup("test")
    ds = dm.datasets["test"]
    poses = ev.result.poses
    np.testing.assert_allclose(poses["patch"]["t"], out.eval.result.poses["patch"]["t"], atol=1e-5)  # batch 1 vs 2
    for i in range(len(ds)):
        frame = ds.frames[i]
        full = ds.load_frame(i)  # the full frame: the Predictor crops the ROI itself
        pred = predictor(full["quad"], frame["K"], [frame["bbox"]], [frame["obj_id"]])
        assert int(poses["patch"]["im_id"][i]) == frame["im_id"]
        for m in ("patch", "ransac"):
            got, ref = pred.poses[m], poses[m]
            assert bool(got.success[0]) == bool(ref["success"][i])
            if ref["success"][i]:
                np.testing.assert_allclose(got.R[0].numpy(), ref["R"][i], atol=1e-5)
                np.testing.assert_allclose(got.t[0].numpy(), ref["t"][i], atol=1e-6)


def test_predictor_takes_16_bit_colour_raw_frames(trained):
    # a 12-bit colour mosaic stored in the high bits of uint16 (IMX250MYR cameras): the same poses as
    # the quadruplet demosaiced by hand (tests/polar/test_mosaic.py checks demosaic) scaled by 1 / 4095
    _, _, out = trained
    predictor = Predictor(out.best_ckpt)
    counts = torch.from_numpy(np.random.default_rng(0).integers(0, 4096, size=(48, 64))).to(torch.int32)
    raw = (counts << 4).to(torch.uint16)
    K, box = np.array([[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]]), [[20, 12, 24, 20]]
    obj = int(next(iter(predictor.objects)))
    got = predictor(raw, K, box, [obj], pattern="rgb", bits=12, align="high")
    quad = demosaic(raw[None], "rgb", bits=12, align="high")[0] / 4095.0
    assert quad.max() > 0.99
    ref = predictor(quad, K, box, [obj])
    torch.testing.assert_close(got.output.nocs, ref.output.nocs, rtol=0, atol=1e-6)
    torch.testing.assert_close(got.poses["patch"].t, ref.poses["patch"].t, rtol=0, atol=1e-6)


def test_predictor_rejects_unknown_objects(trained):
    _, _, out = trained
    predictor = Predictor(out.best_ckpt)
    with pytest.raises(ValueError, match="unknown objects"):
        predictor(torch.rand(4, 3, 32, 32), np.eye(3), [[4, 4, 8, 8]], [99])


def test_eval_takes_the_training_runs_data_and_overrides(trained, tmp_path):
    from pppkit.apps.evaluate import data_config_from_run

    root, _, out = trained
    ckpt = f"ckpt={out.best_ckpt}"
    cfg = compose("eval", [ckpt, "data.batch_size=1", "+data.extra=3"])
    data = data_config_from_run(cfg, [ckpt, "data.batch_size=1", "+data.extra=3"])
    assert data.name == "smoke" and list(data.objects) == ["can"] and data.root == str(root / "data")
    assert data.batch_size == 1 and data.extra == 3  # the command line wins
    chosen = compose("eval", [ckpt, "data=layout"])
    assert data_config_from_run(chosen, [ckpt, "data=layout"]) is chosen.data
    off = compose("eval", [ckpt, "data_from_run=false"])
    assert data_config_from_run(off, [ckpt, "data_from_run=false"]).name == "sim"
    (tmp_path / "checkpoints").mkdir()
    moved = tmp_path / "checkpoints" / "best.ckpt"
    moved.write_bytes(out.best_ckpt.read_bytes())
    lone = compose("eval", [f"ckpt={moved}"])  # no config.yaml beside it: the checkpoint says what it was trained on
    assert data_config_from_run(lone, [f"ckpt={moved}"]) == data_config_from_run(cfg, [ckpt])


def test_eval_command_line_on_a_run_needs_no_data_overrides(trained, tmp_path):
    import subprocess
    import sys

    root, _, out = trained
    args = [f"ckpt={out.best_ckpt}", "eval.overlays=0", "eval.sheet=0", f"hydra.run.dir={tmp_path}"]
    code = "from pppkit.apps.cli import evaluate; evaluate()"
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["info"]["num_rois"] == _test_frames(root)  # the smoke run's test split, not the default dataset
    _assert_same_figures(_without_times(report["metrics"]), _without_times(out.eval.report["metrics"]))


def test_report_embeds_its_pictures_with_relative_links(trained):
    import re
    from pathlib import Path

    _, _, out = trained
    md_path = out.eval.files["report_md"]
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md_path.read_text())
    assert {"pictures/overlays_patch.png", "pictures/sheet.png"} <= set(links), links
    for link in links:
        assert not Path(link).is_absolute() and (md_path.parent / link).is_file(), link


def test_overlay_titles_name_the_object_and_its_error(trained, tmp_path, monkeypatch):
    from pppkit.reporting import evaluation

    root, data, out = trained
    seen = {}

    def capture(path, images, labels=None, cols=4):
        seen["labels"] = list(labels)
        return path

    monkeypatch.setattr(evaluation, "save_overlays", capture)
    run_eval(compose("eval", [f"ckpt={out.best_ckpt}", *data, "eval.sheet=0", "eval.overlays=2"]), tmp_path)
    assert len(seen["labels"]) == 2
    for label in seen["labels"]:
        assert label.startswith("can im "), label
        assert ("ADD(-S)" in label and " mm (" in label and " d)" in label) or "no pose" in label, label
