"""models_info.json: mm on disk <-> metres in memory, symmetries, clear errors."""

import json

import numpy as np
import pytest
import torch

from pppkit.geometry import symmetry_transforms
from pppkit.io import load_models_info, save_models_info

ENTRY_MM = {
    "diameter": 120.5,
    "min_x": -30.0,
    "min_y": -30.0,
    "min_z": -45.0,
    "size_x": 60.0,
    "size_y": 60.0,
    "size_z": 90.0,
    "symmetries_discrete": [[1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 12.0, 0, 0, 0, 1]],
    "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 6.0]}],
}


def _write(tmp_path, data, name="models_info.json"):
    p = tmp_path / name
    p.write_text(json.dumps(data))
    return p


def test_load_converts_to_metres(tmp_path):
    info = load_models_info(_write(tmp_path, {"7": ENTRY_MM, "2": {**ENTRY_MM, "extra": "kept"}}))
    assert list(info) == [2, 7]
    e = info[7]
    assert e["diameter"] == pytest.approx(0.1205)
    assert e["min_z"] == pytest.approx(-0.045) and e["size_x"] == pytest.approx(0.06)
    np.testing.assert_allclose(e["extents"], [0.06, 0.06, 0.09])
    assert e["symmetries_discrete"][0][11] == pytest.approx(0.012) and e["symmetries_discrete"][0][5] == -1
    assert e["symmetries_continuous"][0]["offset"] == pytest.approx([0, 0, 0.006])
    assert e["unit"] == "m" and info[2]["extra"] == "kept"


def test_symmetries_from_loaded_entry_match_raw_entry(tmp_path):
    loaded = load_models_info(_write(tmp_path, {"1": ENTRY_MM}))[1]
    R_a, t_a = symmetry_transforms(loaded, dtype=torch.float64)
    R_b, t_b = symmetry_transforms(ENTRY_MM, dtype=torch.float64)
    assert torch.allclose(R_a, R_b) and torch.allclose(t_a, t_b, atol=1e-15)
    assert R_a.shape[0] == 630


def test_round_trip(tmp_path):
    p = _write(tmp_path, {"1": ENTRY_MM})
    info = load_models_info(p)
    q = tmp_path / "out" / "models_info.json"
    save_models_info(q, info)
    raw = json.loads(q.read_text())
    assert set(raw["1"]) == set(ENTRY_MM)  # no 'extents' / 'unit' on disk
    for key in ("diameter", "min_x", "size_z"):
        assert raw["1"][key] == pytest.approx(ENTRY_MM[key])
    assert raw["1"]["symmetries_discrete"][0][11] == pytest.approx(12.0)
    assert raw["1"]["symmetries_continuous"][0]["offset"] == pytest.approx([0, 0, 6.0])
    again = load_models_info(q)[1]
    np.testing.assert_allclose(again["extents"], info[1]["extents"])


def test_save_from_extents_only(tmp_path):
    p = tmp_path / "m.json"
    save_models_info(
        p,
        {
            4: {
                "diameter": 0.1,
                "extents": np.array([0.02, 0.04, 0.08]),
                "symmetries_discrete": [torch.eye(4).reshape(-1)],
            }
        },
    )
    raw = json.loads(p.read_text())["4"]
    assert raw["min_y"] == pytest.approx(-20.0) and raw["size_z"] == pytest.approx(80.0)
    with pytest.raises(ValueError, match="expects metres"):
        save_models_info(p, {4: {**ENTRY_MM, "unit": "mm"}})


@pytest.mark.parametrize(
    "data, match",
    [
        ({"1": {k: v for k, v in ENTRY_MM.items() if k != "diameter"}}, r"object 1 is missing key 'diameter'"),
        ({"1": {**ENTRY_MM, "size_y": "big"}}, r"object 1\.size_y"),
        ({"x": ENTRY_MM}, r"key 'x' is not an integer"),
        ({"1": {**ENTRY_MM, "symmetries_discrete": [[1, 0, 0]]}}, r"symmetries_discrete\[0\] must be 16 numbers"),
        (
            {"1": {**ENTRY_MM, "symmetries_continuous": [{"axis": [0, 0, 1]}]}},
            r"symmetries_continuous\[0\] is missing key 'offset'",
        ),
        ([1, 2], "expected a JSON object"),
    ],
)
def test_errors_name_file_and_key(tmp_path, data, match):
    p = _write(tmp_path, data)
    with pytest.raises(ValueError, match=match) as err:
        load_models_info(p)
    assert str(p) in str(err.value)


def test_corrupt_json_names_file(tmp_path):
    p = tmp_path / "models_info.json"
    p.write_text('{"1": {')
    with pytest.raises(ValueError, match="invalid JSON") as err:
        load_models_info(p)
    assert str(p) in str(err.value)
