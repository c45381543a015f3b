"""The eta ablation's data-level override: data.etas gives the priors one refractive index at training, validation and test."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module

from pppkit.apps.data import build_datamodule, object_info
from pppkit.data import DEFAULT_CAMERA, PolarDataModule, write_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("eta")
    write_dataset(
        root,
        ["can", "fork"],
        num_frames=6,
        camera=DEFAULT_CAMERA.scaled(0.2),
        train_fraction=0.5,
        val_fraction=0.5,
        write_depth=False,
        progress=False,
    )
    return root


def _etas(dm: PolarDataModule) -> dict[str, set[float]]:
    """The eta of every sample of each split, and of the object facts a checkpoint stores."""
    out = {}
    for name, loader in (
        ("train", dm.train_dataloader()),
        ("val", dm.val_dataloader()),
        ("test", dm.test_dataloader()),
    ):
        out[name] = {round(float(e), 6) for batch in loader for e in batch["eta"]}
    out["objects"] = {round(float(o["eta"]), 6) for o in object_info(dm)}
    return out


def _module(root, **kwargs) -> PolarDataModule:
    return PolarDataModule(
        str(root),
        ["can", "fork"],
        roi={"in_size": 32, "out_size": 8},
        batch_size=2,
        num_workers=0,
        num_points=50,
        cache_bytes=0,
        **kwargs,
    )


def test_every_split_gets_the_override(dataset):
    own = _etas(_module(dataset))
    assert own["test"] == {1.35, 2.75} and own["objects"] == {1.35, 2.75}  # can (aluminium composite), fork (steel)
    assert _etas(_module(dataset, etas=1.5)) == {"train": {1.5}, "val": {1.5}, "test": {1.5}, "objects": {1.5}}
    per_name = _etas(_module(dataset, etas={"fork": 1.6}))
    assert per_name["test"] == {1.35, 1.6} and per_name["objects"] == {1.35, 1.6}


def test_through_the_data_config(dataset):
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        cfg = compose("train", [f"data.root={dataset}", "data.objects=[can]", "data.etas=1.5", "data.num_workers=0"])
    dm = build_datamodule(cfg.data, 0)
    assert {float(o["eta"]) for o in object_info(dm)} == {1.5}
    assert {float(e) for e in next(iter(dm.test_dataloader()))["eta"]} == {1.5}


def test_bad_overrides_are_refused(dataset):
    with pytest.raises(ValueError, match="etas: refractive indices must be > 1"):
        _module(dataset, etas=1.0)
    with pytest.raises(ValueError, match="etas: refractive indices must be > 1"):
        _module(dataset, etas={"can": 0.9})
    with pytest.raises(ValueError, match="on-disk datasets"):
        PolarDataModule(None, ["can"], etas=1.5)
