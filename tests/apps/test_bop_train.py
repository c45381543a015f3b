"""A multi-object BOP-layout dataset (a render with an annotated companion, annotated, written as BOP)
trains with data=bop and evaluates; the results CSV names BOP's scenes and images."""

from __future__ import annotations

import json

from lit_support import TINY, compose

from pppkit.apps.evaluate import run_eval
from pppkit.apps.train import run_train
from pppkit.data import BOP_TARGETS, annotate_dataset, write_bop_dataset, write_dataset
from pppkit.io import read_bop_results
from pppkit.sim import DEFAULT_CAMERA


def test_trains_and_evaluates_on_a_multi_object_bop_dataset(tmp_path):
    src, bop = tmp_path / "sim", tmp_path / "bop"
    write_dataset(
        src,
        ["cup"],
        num_frames=6,
        seed=1,
        camera=DEFAULT_CAMERA.scaled(0.25),
        train_fraction=0.5,
        config={"companions": ["can"], "num_clutter": [0, 0], "distance": [0.45, 0.5]},
        progress=False,
    )
    annotate_dataset(src, progress=False, overwrite=True)
    write_bop_dataset(src, bop, splits=("train", "test"))
    data = [
        "data=bop",
        f"data.root={bop}",
        "data.name=pppbop",
        "data.val_fraction=0.34",
        "data.cache_bytes=0",
        "data.batch_size=2",
        "data.num_points=200",
        "data.test_min_visib_fract=0.0",
    ]
    cfg = compose(
        "train", [*TINY, *data, "trainer.max_steps=2", "trainer.check_val_every_n_epoch=1", "eval_after_fit=false"]
    )
    out = run_train(cfg, tmp_path / "train")
    assert out.global_step == 2 and out.last_ckpt.is_file()
    ev_cfg = compose("eval", [*data, f"ckpt={out.last_ckpt}", "data.num_workers=0", "eval.overlays=0", "eval.sheet=0"])
    ev = run_eval(ev_cfg, tmp_path / "eval")
    rows = read_bop_results(ev.files["bop_patch"])
    targets = json.loads((bop / BOP_TARGETS).read_text())
    assert {(r["scene_id"], r["im_id"], r["obj_id"]) for r in rows} == {
        (t["scene_id"], t["im_id"], t["obj_id"]) for t in targets
    }
    assert {r["obj_id"] for r in rows} == {1, 3}  # the cup and its companion, the can
