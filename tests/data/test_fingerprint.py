"""Dataset fingerprints: a cached dataset is reused only when it was rendered with the same settings."""

from __future__ import annotations

import json

import pytest

from pppkit.data import (
    DEFAULT_CAMERA,
    DatasetMismatchError,
    Material,
    fingerprint_diff,
    fingerprint_hash,
    get_object,
    load_fingerprint,
    load_split,
    write_dataset,
)

CAM = DEFAULT_CAMERA.scaled(0.1)  # 61 x 51: renders in milliseconds


def _render(root, objects=("can",), frames=2, **kwargs):
    kwargs.setdefault("camera", CAM)
    return write_dataset(root, list(objects), num_frames=frames, progress=False, **kwargs)


def _files(root):
    """Relative path -> bytes of every file of the dataset (the records included)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_the_fingerprint_names_what_rendered_the_dataset(tmp_path):
    _render(tmp_path)
    stored = json.loads((tmp_path / "fingerprint.json").read_text())
    fp = stored["fingerprint"]
    assert stored["hash"] == fingerprint_hash(fp)
    assert fp["camera"] == {"width": 61, "height": 51, "fx": CAM.fx, "fy": CAM.fy, "cx": CAM.cx, "cy": CAM.cy}
    assert fp["scene"]["bits"] == 8 and fp["seed"] == 0 and fp["write_depth"] is True
    assert fp["split"] == {"train_fraction": 0.1, "val_fraction": 0.1}
    assert fp["objects"]["can"]["obj_id"] == 3 and fp["objects"]["can"]["material"]["kind"] == "metal"
    assert len(fp["objects"]["can"]["mesh_sha256"]) == 64 and isinstance(fp["renderer"], int)
    assert load_fingerprint(tmp_path) == fp


def test_same_settings_only_add_frames(tmp_path):
    _render(tmp_path, frames=2)
    before = _files(tmp_path)
    split_before = load_split(tmp_path)
    out = _render(tmp_path, frames=4)
    assert (out["rendered"], out["skipped"]) == (2, 2)
    after = _files(tmp_path)
    for name, data in before.items():  # the frames (images and records) already there are untouched
        if name.startswith("can/") and "/scene_" not in name and not name.endswith(".json"):
            assert after[name] == data, name
    assert after["fingerprint.json"] == before["fingerprint.json"]
    split_after = load_split(tmp_path)
    for key in ("train", "val", "test"):
        assert set(split_before[key]["can"]) <= set(split_after[key]["can"])


@pytest.mark.parametrize(
    ("change", "keys"),
    [
        (
            {"camera": DEFAULT_CAMERA.scaled(0.12)},
            {"camera.width", "camera.height", "camera.fx", "camera.fy", "camera.cx", "camera.cy"},
        ),
        ({"config": {"bits": 16}}, {"scene.bits"}),
        ({"config": {"noise": False, "num_clutter": [1, 1]}}, {"scene.noise", "scene.num_clutter"}),
        ({"seed": 5}, {"seed"}),
        ({"train_fraction": 0.5}, {"split.train_fraction"}),
        ({"write_depth": False}, {"write_depth"}),
    ],
)
def test_other_settings_are_refused_naming_the_keys_and_the_ways_out(tmp_path, change, keys):
    _render(tmp_path)
    before = _files(tmp_path)
    with pytest.raises(DatasetMismatchError) as err:
        _render(tmp_path, frames=3, **change)
    message = str(err.value)
    for key in keys:
        assert key in message
    assert "data.name" in message and "data.overwrite=true" in message and str(tmp_path) in message
    assert _files(tmp_path) == before  # nothing rendered, nothing rewritten


def test_an_objects_material_or_mesh_is_part_of_its_fingerprint(tmp_path):
    _render(tmp_path)
    other = get_object("can", material=Material("metal", eta=2.75, ior=complex(1.2, 7.0)))
    with pytest.raises(DatasetMismatchError, match=r"objects\.can\.material\.ior"):
        _render(tmp_path, objects=[other])
    box = {"name": "can", "path": str(_box_mesh(tmp_path)), "material": {"kind": "metal", "eta": 2.75}, "obj_id": 3}
    with pytest.raises(DatasetMismatchError, match=r"objects\.can\.mesh_sha256"):
        _render(tmp_path, objects=[box])


def _box_mesh(tmp_path):
    import trimesh

    path = tmp_path.parent / f"{tmp_path.name}_box.stl"
    trimesh.creation.box((40.0, 50.0, 60.0)).export(path)
    return path


def test_overwrite_renders_afresh_byte_identical_to_a_new_root(tmp_path):
    _render(tmp_path / "a", frames=3)
    new = {"camera": DEFAULT_CAMERA.scaled(0.12), "config": {"bits": 16}}
    out = _render(tmp_path / "a", frames=2, overwrite=True, **new)
    assert (out["rendered"], out["skipped"]) == (2, 0)
    _render(tmp_path / "b", frames=2, **new)
    assert _files(tmp_path / "a") == _files(tmp_path / "b")  # frame 2 of the old render is gone too


def test_overwrite_keeps_a_matching_dataset(tmp_path):
    _render(tmp_path, frames=2)
    out = _render(tmp_path, frames=2, overwrite=True)
    assert (out["rendered"], out["skipped"]) == (0, 2)


def test_a_render_without_a_fingerprint_is_not_trusted(tmp_path):
    _render(tmp_path)
    (tmp_path / "fingerprint.json").unlink()  # as pppkit wrote datasets before fingerprints
    with pytest.raises(DatasetMismatchError, match="without fingerprint.json") as err:
        _render(tmp_path, frames=3)
    assert "data=layout" in str(err.value) and "data.overwrite=true" in str(err.value)
    out = _render(tmp_path, frames=2, overwrite=True)
    assert out["rendered"] == 2 and load_fingerprint(tmp_path) is not None


def test_overwrite_deletes_only_what_a_render_wrote(tmp_path):
    _render(tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "other").mkdir()
    _render(tmp_path, seed=1, overwrite=True)
    assert (tmp_path / "notes.txt").read_text() == "mine" and (tmp_path / "other").is_dir()


def test_objects_added_by_a_later_call_join_the_fingerprint(tmp_path):
    _render(tmp_path, objects=["can"])
    _render(tmp_path, objects=["cup"])
    fp = load_fingerprint(tmp_path)
    assert sorted(fp["objects"]) == ["can", "cup"]
    _render(tmp_path, objects=["can", "cup"], frames=3)  # both match: frames are added
    with pytest.raises(DatasetMismatchError, match="seed"):
        _render(tmp_path, objects=["cup"], seed=2)


def test_fingerprint_diff_compares_shared_objects_unless_asked():
    a = {"seed": 0, "objects": {"cup": {"obj_id": 1}}}
    b = {"seed": 0, "objects": {"cup": {"obj_id": 2}, "can": {"obj_id": 3}}}
    assert fingerprint_diff(a, b) == ["objects.cup.obj_id"]
    assert fingerprint_diff(a, b, objects="all") == ["objects.can", "objects.cup.obj_id"]
    assert fingerprint_diff(a, a) == []


def test_a_corrupt_fingerprint_file_is_named(tmp_path):
    (tmp_path / "fingerprint.json").write_text("{not json")
    with pytest.raises(DatasetMismatchError, match="fingerprint.json"):
        load_fingerprint(tmp_path)


def _perturb_floats(value, factor):
    """The JSON value with every float scaled by ``factor`` (what another CPU's last bits look like)."""
    if isinstance(value, dict):
        return {k: _perturb_floats(v, factor) for k, v in value.items()}
    if isinstance(value, list):
        return [_perturb_floats(v, factor) for v in value]
    return value * factor if isinstance(value, float) else value


@pytest.mark.parametrize("factor, accepted", [(1 + 4e-16, True), (1 + 1e-12, True), (1 + 1e-6, False)])
def test_a_dataset_from_another_cpu_is_not_refused_for_last_bit_floats(tmp_path, factor, accepted):
    _render(tmp_path)
    path = tmp_path / "fingerprint.json"
    stored = json.loads(path.read_text())
    stored["fingerprint"] = _perturb_floats(stored["fingerprint"], factor)
    path.write_text(json.dumps(stored))
    if accepted:
        assert _render(tmp_path)["skipped"] == 2
    else:
        with pytest.raises(DatasetMismatchError, match="camera.fx"):
            _render(tmp_path)


def test_render_fingerprint_names_the_training_fraction():
    from pppkit.data import SceneConfig, render_fingerprint

    fp = render_fingerprint(
        [get_object("can")], CAM, SceneConfig(), 0, train_fraction=0.3, val_fraction=0.2, write_depth=True
    )
    assert fp["split"] == {"train_fraction": 0.3, "val_fraction": 0.2}
