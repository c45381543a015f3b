"""BOP results CSV: round trip, on-disk format (R row-major, t mm), per-image time, names, errors."""

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

import pppkit.conf
from pppkit.inference.rois import METHODS
from pppkit.io import bop_dataset_name, bop_results_filename, bop_rows, read_bop_results, write_bop_results

CONF = Path(pppkit.conf.__file__).parent


def _rows(n=5):
    Rs = Rotation.random(n, random_state=0).as_matrix()
    rng = np.random.default_rng(0)
    return [
        {
            "scene_id": 1 + i // 3,
            "im_id": i // 2,
            "obj_id": 1 + i % 6,
            "score": float(rng.random()),
            "R": Rs[i],
            "t": rng.normal(size=3) * 0.1 + [0, 0, 0.6],
            "time": 0.05 * (i // 2),
        }
        for i in range(n)
    ]


def test_round_trip_exact(tmp_path):
    rows = _rows()
    p = tmp_path / bop_results_filename("pppnet", "phocal", "test")
    write_bop_results(p, rows)
    back = read_bop_results(p)
    assert len(back) == len(rows)
    for a, b in zip(rows, back):
        for k in ("scene_id", "im_id", "obj_id", "score", "time"):
            assert a[k] == b[k]
        np.testing.assert_array_equal(a["R"], b["R"])
        np.testing.assert_allclose(b["t"], a["t"], rtol=1e-15, atol=0)


def test_file_format(tmp_path):
    p = tmp_path / "x_y-test.csv"
    R = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])
    write_bop_results(
        p, [{"scene_id": 2, "im_id": 9, "obj_id": 4, "score": 0.5, "R": R, "t": [0.001, -0.25, 1.5], "time": -1}]
    )
    header, line = p.read_text().splitlines()
    assert header == "scene_id,im_id,obj_id,score,R,t,time"
    fields = line.split(",")
    assert fields[:4] == ["2", "9", "4", "0.5"]
    assert [float(v) for v in fields[4].split()] == list(range(1, 10))  # row-major
    assert [float(v) for v in fields[5].split()] == [1.0, -250.0, 1500.0]  # millimetres
    assert float(fields[6]) == -1


def test_one_time_per_image_and_finite_poses(tmp_path):
    rows = _rows(2)
    rows[1].update(scene_id=rows[0]["scene_id"], im_id=rows[0]["im_id"], time=rows[0]["time"] + 1)
    with pytest.raises(ValueError, match="one time per image"):
        write_bop_results(tmp_path / "a.csv", rows)
    bad = _rows(1)
    bad[0]["R"] = np.full((3, 3), np.nan)
    with pytest.raises(ValueError, match="non-finite"):
        write_bop_results(tmp_path / "a.csv", bad)
    with pytest.raises(ValueError, match=r"row 0 is missing keys \['score'\]"):
        write_bop_results(tmp_path / "a.csv", [{k: v for k, v in _rows(1)[0].items() if k != "score"}])


def test_bop_rows_from_tensors_skips_failures(tmp_path):
    R = torch.eye(3).expand(3, 3, 3)
    t = torch.tensor([[0.0, 0.0, 0.5], [math.nan] * 3, [0.1, 0.0, 0.5]], dtype=torch.float64)
    rows = bop_rows(
        torch.tensor([1, 1, 1]),
        torch.tensor([0, 0, 1]),
        torch.tensor([3, 4, 3]),
        R,
        t,
        score=torch.tensor([0.9, 0.1, 0.8]),
        time=torch.tensor([0.064, 0.064, 0.07]),
        success=torch.tensor([True, False, True]),
    )
    assert [(r["im_id"], r["obj_id"]) for r in rows] == [(0, 3), (1, 3)]
    assert rows[0]["score"] == pytest.approx(0.9) and rows[1]["time"] == pytest.approx(0.07)
    write_bop_results(tmp_path / "r.csv", rows)
    np.testing.assert_allclose(read_bop_results(tmp_path / "r.csv")[1]["t"], [0.1, 0.0, 0.5])
    with pytest.raises(ValueError, match="B=3"):
        bop_rows([1, 1, 1], [0, 0, 1], [3, 4, 3], R[:2], t)


def toolkit_parse_result_filename(path):
    """The BOP toolkit's ``inout.parse_result_filename`` rule, written from its documented behaviour:
    base name up to the first '.', method up to the first '_', then DATASET-SPLIT[-SPLITTYPE]."""
    name = Path(path).name.split(".")[0]
    info = name.split("_")
    method = info[0]
    dataset_info = info[1].split("-")  # IndexError for 'pppnet.patch_sim-test.csv', as in the toolkit
    return {
        "method": method,
        "dataset": dataset_info[0],
        "split": dataset_info[1],
        "split_type": dataset_info[2] if len(dataset_info) > 2 else None,
    }


def test_toolkit_rule_refuses_the_old_names():
    with pytest.raises(IndexError):
        toolkit_parse_result_filename("pppnet.patch_sim-test.csv")
    assert toolkit_parse_result_filename("pppnet-patch_sim-test.csv")["method"] == "pppnet-patch"


def _data_names():
    """Every dataset name pppkit's configs give (data.name of each data config and experiment)."""
    names = set()
    for path in sorted(CONF.glob("data/*.yaml")) + sorted(CONF.glob("experiment/*.yaml")):
        cfg = OmegaConf.load(path)
        name = cfg.get("name") if path.parent.name == "data" else OmegaConf.select(cfg, "data.name")
        if name is not None:
            names.add(str(name))
    assert {"sim", "real", "demo"} <= names
    return sorted(names)


@pytest.mark.parametrize("solver", METHODS)
@pytest.mark.parametrize("dataset", [*_data_names(), "ppp_real-v2", "my.sim"])
@pytest.mark.parametrize("split", ["test", "val"])
def test_every_written_name_parses_back(solver, dataset, split):
    # the names evaluate() writes: <method_name>-<solver>_<bop_dataset_name(data.name)>-<split>.csv
    name = bop_results_filename(f"pppnet-{solver}", bop_dataset_name(dataset), split)
    parsed = toolkit_parse_result_filename(name)
    assert parsed == {
        "method": f"pppnet-{solver}",
        "dataset": bop_dataset_name(dataset),
        "split": split,
        "split_type": None,
    }
    assert name.endswith(".csv") and name.count(".") == 1


def test_filenames():
    assert bop_results_filename("pppnet", "phocal", "test") == "pppnet_phocal-test.csv"
    assert bop_results_filename("pppnet-patch", "phocal", "test") == "pppnet-patch_phocal-test.csv"
    name = bop_results_filename("pppnet", "tless", "test", "primesense")
    assert name == "pppnet_tless-test-primesense.csv"
    assert toolkit_parse_result_filename(name)["split_type"] == "primesense"
    bad = [
        ("ppp_net", "phocal", "test"),
        ("pppnet.patch", "phocal", "test"),
        ("pppnet", "pho-cal", "test"),
        ("pppnet", "pho_cal", "test"),
        ("pppnet", "pho.cal", "test"),
        ("pppnet", "phocal", ""),
        ("pppnet", "phocal", "te-st"),
        ("pppnet", "phocal", "test", "a_b"),
    ]
    for args in bad:
        with pytest.raises(ValueError, match="BOP toolkit parses"):
            bop_results_filename(*args)


def test_dataset_name_mapping():
    assert bop_dataset_name("ppp_real-v2.1") == "ppprealv21"
    assert bop_dataset_name("sim") == "sim"
    with pytest.raises(ValueError, match="no letter or digit"):
        bop_dataset_name("_-.")


def test_reader_errors(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("scene_id,im_id,obj_id,score,R,t\n")
    with pytest.raises(ValueError, match="expected header"):
        read_bop_results(p)
    p.write_text("scene_id,im_id,obj_id,score,R,t,time\n1,2,3,0.5,1 0 0 0 1 0 0 0,0 0 500,-1\n")
    with pytest.raises(ValueError, match="line 2: R must have 9"):
        read_bop_results(p)
    p.write_text("scene_id,im_id,obj_id,score,R,t,time\n1,2,x,0.5,1 0 0 0 1 0 0 0 1,0 0 500,-1\n")
    with pytest.raises(ValueError, match=f"{p}: line 2"):
        read_bop_results(p)
