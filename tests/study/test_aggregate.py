"""Aggregation of fabricated runs with known figures: mean / spread over seeds, missing runs, the files written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pppkit.study import SPREAD, aggregate_runs, expand_study, format_spread, read_run_figures, spread, write_study
from pppkit.study.timing import timing_summary

STUDY = {"name": "fab", "objects": ["cup", "fork"], "variants": {"rgb": ["model=rgb"], "full": []}, "seeds": [0, 1, 2]}
# (object, variant) -> Patch-PnP ADD(-S)@0.1d of seeds 0, 1, 2 (None: the run did not finish)
PATCH = {
    ("cup", "rgb"): [0.50, 0.60, 0.70],
    ("cup", "full"): [0.80, 0.90, None],
    ("fork", "rgb"): [0.10, 0.30, 0.20],
    ("fork", "full"): [0.55, None, None],
}


def _fabricate(study_dir, obj, variant, seed, patch):
    run = study_dir / "runs" / f"{obj}-{variant}-s{seed}"
    (run / "eval").mkdir(parents=True)
    normals = (
        {"mean": 10.0 + seed, "median": 8.0 + 2 * seed, "pct_11_25": 60.0 - seed, "pixels": 100}
        if variant == "full"
        else {"mean": float("nan"), "median": float("nan"), "pct_11_25": float("nan"), "pixels": 0}
    )
    report = {
        "summary": {
            "patch": {"add_s@0.1d": patch, "add_s@0.05d": patch / 2, "re_median": 5.0, "te_median": 0.01},
            "ransac": {"add_s@0.1d": patch - 0.05, "add_s@0.05d": 0.1, "re_median": 6.0, "te_median": 0.02},
            "normals": normals,
        }
    }
    (run / "eval" / "report.json").write_text(json.dumps(report))
    timing = timing_summary([{"start_step": 0, "end_step": 100, "wall_s": 50.0 + seed, "val_s": 10.0, "samples": 1600}])
    (run / "run.json").write_text(json.dumps({"global_step": 100, "timing": timing, "report": "eval/report.json"}))


@pytest.fixture
def fabricated(tmp_path):
    for (obj, variant), values in PATCH.items():
        for seed, v in enumerate(values):
            if v is not None:
                _fabricate(tmp_path, obj, variant, seed, v)
    # a run that started and was killed: a checkpoint folder, no run.json -> missing
    (tmp_path / "runs" / "fork-full-s1" / "checkpoints").mkdir(parents=True)
    return tmp_path


def test_mean_and_spread_over_seeds_match_numpy(fabricated):
    runs = expand_study(STUDY)
    summary = aggregate_runs(runs, {r.name: read_run_figures(fabricated / "runs" / r.name) for r in runs})
    assert summary["spread"] == SPREAD
    for cell in summary["cells"]:
        values = [v for v in PATCH[(cell["object"], cell["variant"])] if v is not None]
        stats = cell["figures"]["patch/add_s@0.1d"]
        assert stats["n"] == len(values) and stats["mean"] == pytest.approx(np.mean(values))
        assert stats["std"] == (pytest.approx(np.std(values, ddof=1)) if len(values) > 1 else None)
        assert (stats["min"], stats["max"]) == (min(values), max(values))
        assert cell["figures"]["ransac/add_s@0.1d"]["mean"] == pytest.approx(np.mean(values) - 0.05)
        assert cell["seeds"] == [s for s, v in enumerate(PATCH[(cell["object"], cell["variant"])]) if v is not None]
    full_cup = next(c for c in summary["cells"] if (c["object"], c["variant"]) == ("cup", "full"))
    assert full_cup["figures"]["normals/median"]["mean"] == pytest.approx(np.mean([8.0, 10.0]))
    assert full_cup["figures"]["normals/pct_11_25"]["min"] == 59.0
    rgb_cup = next(c for c in summary["cells"] if (c["object"], c["variant"]) == ("cup", "rgb"))
    assert rgb_cup["figures"]["normals/mean"]["n"] == 0  # no normals head: NaN in the report, unknown here
    assert summary["missing"] == ["cup-full-s2", "fork-full-s1", "fork-full-s2"]
    row = next(r for r in summary["runs"] if r["name"] == "fork-rgb-s1")
    assert (row["steps"], row["wall_s"], row["samples_per_s"]) == (100, 51.0, pytest.approx(1600 / 41.0))
    assert summary["steps"] == [100]


def test_files_written_and_missing_runs_marked(fabricated):
    files = write_study(fabricated, STUDY, "demo")
    for key in ("json", "md", "bars", "curves"):
        assert files[key].is_file() and files[key].stat().st_size > 0, key
    assert files["bars"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = files["md"].read_text()
    assert "| cup | rgb | 3/3 | 60.0 ± 10.0 (50.0–70.0) | 55.0 ± 10.0 (45.0–65.0) |" in md
    assert "| fork | full | 1/3 | 55.0 | 50.0 |" in md
    assert "**missing: cup-full-s2, fork-full-s1, fork-full-s2**" in md and "| fork-full-s1 | **missing** |" in md
    assert "![study](study.png)" in md and "![curves](curves.png)" in md
    data = json.loads(files["json"].read_text())
    assert data["experiment"] == "demo" and data["study"]["variants"] == {"rgb": ["model=rgb"], "full": []}
    assert len(data["runs"]) == 12 and sum(r["finished"] for r in data["runs"]) == 9


def test_difference_to_the_reference_variant(fabricated):
    md = write_study(fabricated, STUDY, "demo")["md"].read_text()
    assert "## Difference to `rgb` (Patch-PnP ADD(-S)@0.1d, points)" in md
    assert "| cup | full | +25.0 | 2 vs 3 | yes |" in md  # 0.85 vs 0.60; every full seed above every rgb seed
    assert "| fork | full | +35.0 | 1 vs 3 | no |" in md  # one seed: never called separated
    flipped = write_study(fabricated, {**STUDY, "reference": "full"}, "demo")
    rows = json.loads(flipped["json"].read_text())["comparison"]
    assert [(r["object"], r["variant"], round(100 * r["delta"], 1)) for r in rows] == [
        ("cup", "rgb", -25.0),
        ("fork", "rgb", -35.0),
    ]


def test_unequal_steps_are_flagged(fabricated):
    record = json.loads((fabricated / "runs" / "cup-rgb-s0" / "run.json").read_text())
    record["global_step"] = 60
    (fabricated / "runs" / "cup-rgb-s0" / "run.json").write_text(json.dumps(record))
    md = write_study(fabricated, STUDY, "demo")["md"].read_text()
    assert "the runs differ in optimisation steps: [60, 100]" in md


def test_spread_and_cells_edge_cases():
    assert spread([]) == {"n": 0, "mean": None, "std": None, "min": None, "max": None, "values": []}
    assert spread([0.25])["std"] is None and format_spread(spread([0.25]), 100) == "25.0"
    assert format_spread(spread([1.0, 2.0, 4.0])) == f"2.3 ± {np.std([1, 2, 4], ddof=1):.1f} (1.0–4.0)"


def test_timing_summary_sums_segments():
    segments = [
        {"start_step": 0, "end_step": 40, "wall_s": 30.0, "val_s": 5.0, "samples": 640},
        {"start_step": 50, "end_step": 100, "wall_s": 40.0, "val_s": 10.0, "samples": 800},
    ]
    s = timing_summary(segments)
    assert (s["steps"], s["wall_s"], s["val_s"], s["samples"], s["segments"]) == (90, 70.0, 15.0, 1440, 2)
    assert s["samples_per_s"] == pytest.approx(1440 / 55.0)
