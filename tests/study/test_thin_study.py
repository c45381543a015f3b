"""The thin-parts studies: their matrices and that every run composes to a valid training config."""

from __future__ import annotations

import functools
import operator

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from pppkit.config import config_differences
from pppkit.geometry import RoiConfig
from pppkit.models.decoder import SkipDecoder
from pppkit.study import expand_study, train_overrides
from pppkit.study.hooks import distinct_datasets
from pppkit.study.resolvers import register_resolvers

register_resolvers()


def _study(name: str):
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        return compose("study", [f"study={name}"], return_hydra_config=True).study


def _runs(name: str, experiment: str = "demo", only: tuple[str, ...] | None = None) -> dict:
    """Run name -> the run's composed train config (resolved to plain data, as the job does); ``only``: these runs."""
    study = _study(name)
    out = {}
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        for run in expand_study(study):
            if only is None or run.name in only:
                cfg = compose("train", train_overrides(run, study, experiment))
                out[run.name] = OmegaConf.to_container(cfg, resolve=True)
    return out


def _valid(cfg: dict, dataset: str = "study_cpu") -> None:
    """What a run needs of its config: a decoder for its sizes, its ROI targets, its data regime rendered."""
    model, data = cfg["model"], cfg["data"]
    SkipDecoder([(64, 128, 256, 512)] * 2, model["in_size"], model["out_size"], 8)  # raises on bad sizes
    assert RoiConfig.from_any(data["roi"]).out_size == model["out_size"]  # the ROI follows the model's sizes
    assert data["render"]["extra_train_frames"] == data["extra_train_frames"]
    assert cfg["trainer"]["max_steps"] == 1500 and data["name"] == dataset


def test_thin_drivers_change_one_thing_each_on_the_fork():
    runs = _runs("thin_drivers")
    assert sorted(runs) == sorted(f"fork-{v}-s0" for v in ("base", "nearest", "maps32", "more_data", "maps32_more"))
    for cfg in runs.values():
        _valid(cfg)
    base = runs["fork-base-s0"]
    assert (base["data"]["roi"]["targets"], base["model"]["out_size"], base["data"]["extra_train_frames"]) == (
        "coverage",
        16,
        0,
    )
    assert (
        sorted(base["model"]["branches"]) == ["physical", "polar"] and base["data"]["render"]["train_fraction"] == 0.1
    )

    def changed(name: str) -> set[str]:
        cfg = runs[f"fork-{name}-s0"]
        return {f"{g}.{k}" for g in ("model", "data") for k in config_differences(cfg[g], base[g])}

    assert changed("nearest") == {"data.roi.targets"}
    assert (
        changed("maps32") == {"model.out_size", "data.roi.out_size"}
        and runs["fork-maps32-s0"]["model"]["in_size"] == 64
    )
    # the render section follows data.extra_train_frames: only the number of training-only frames changes
    assert changed("more_data") == {"data.extra_train_frames", "data.render.extra_train_frames"}
    assert runs["fork-more_data-s0"]["data"]["render"] == {**base["data"]["render"], "extra_train_frames": 1200}
    assert changed("maps32_more") == changed("maps32") | changed("more_data")


def test_thin_runs_rgb_and_full_on_three_objects_with_one_recipe():
    names = [r.name for r in expand_study(_study("thin"))]
    assert names == [f"{o}-{v}-s{s}" for o in ("fork", "knife", "bottle") for v in ("rgb", "full") for s in (0, 1)]
    runs = _runs("thin", only=("fork-rgb-s0", "fork-full-s1", "knife-rgb-s1", "bottle-full-s0"))
    for cfg in runs.values():
        _valid(cfg)
        assert (cfg["model"]["out_size"], cfg["data"]["roi"]["targets"], cfg["data"]["extra_train_frames"]) == (
            32,
            "coverage",
            1200,
        )
    assert runs["knife-rgb-s1"]["model"]["branches"]["rgb"] and runs["fork-full-s1"]["model"]["branches"]["physical"]
    # the same data for every variant and seed of an object; the base render is core's (same test frames)
    assert runs["fork-rgb-s0"]["data"] == runs["fork-full-s1"]["data"]
    core = _runs("core", only=("fork-full-s0",))["fork-full-s0"]["data"]["render"]
    assert core == {**runs["fork-rgb-s0"]["data"]["render"], "extra_train_frames": 0}
    glass = _runs("thin_glass")
    assert list(glass) == ["bottle-full-s0", "bottle-single_interface-s0"]
    assert glass["bottle-full-s0"] == runs["bottle-full-s0"]  # the bottle's own 4 interfaces, as in thin
    single = glass["bottle-single_interface-s0"]["model"]
    assert config_differences(single, runs["bottle-full-s0"]["model"]) == ["priors.transmitted"]
    assert single["priors"]["transmitted"] is False


@pytest.mark.parametrize("name", ["thin", "thin_glass"])
def test_thin_paper_recipe_keeps_the_paper_size(name):
    cfg = _runs(name, "paper", only=("bottle-full-s0",))["bottle-full-s0"]
    assert (cfg["model"]["in_size"], cfg["model"]["out_size"], cfg["data"]["extra_train_frames"]) == (256, 64, 1200)


def _probe(name: str, variant: str, objects: tuple[str, ...] = ("fork", "knife")) -> dict[str, tuple[dict, dict]]:
    """A one-seed probe on thin's recipe, per object: its ``full`` run (checked to be thin's) and its ``variant`` run."""
    runs = _runs(name)
    assert list(runs) == [f"{obj}-{v}-s0" for obj in objects for v in ("full", variant)]
    thin = _runs("thin", only=tuple(f"{obj}-full-s0" for obj in objects))
    out = {}
    for obj in objects:
        full = runs[f"{obj}-full-s0"]
        _valid(full)
        assert full == thin[f"{obj}-full-s0"]  # the same run as thin's: its folder is reused
        out[obj] = (full, runs[f"{obj}-{variant}-s0"])
    return out


def test_thin_steps_doubles_only_the_steps_and_its_full_runs_are_thins():
    for full, longer in _probe("thin_steps", "steps3000").values():
        assert config_differences(longer, full) == ["trainer.max_steps"] and longer["trainer"]["max_steps"] == 3000


def test_thin_data_quadruples_only_the_extra_frames_and_its_full_runs_are_thins():
    for full, more in _probe("thin_data", "data4800").values():
        # the render node follows data.extra_train_frames: the study renders the extra frames first
        assert config_differences(more, full) == ["data.extra_train_frames", "data.render.extra_train_frames"]
        assert (full["data"]["extra_train_frames"], more["data"]["extra_train_frames"]) == (1200, 4800)


def test_the_study_renders_each_data_regime_of_an_object():
    """thin_data's two regimes of one object share root and objects: each must still be rendered before the jobs."""
    runs = _runs("thin_data")
    datasets = distinct_datasets(cfg["data"] for cfg in runs.values())
    regimes = sorted((tuple(d["objects"]), d["render"]["extra_train_frames"]) for d in datasets)
    assert regimes == [(("fork",), 1200), (("fork",), 4800), (("knife",), 1200), (("knife",), 4800)]
    assert len(distinct_datasets([runs["fork-full-s0"]["data"]] * 3)) == 1


def test_thin_width_doubles_only_the_encoders_width_and_its_full_runs_are_thins():
    for full, wide in _probe("thin_width", "width64").values():
        _valid(wide)
        # the size node and the two encoders that read it
        assert config_differences(wide, full) == [
            "model.branches.physical.encoder.width",
            "model.branches.polar.encoder.width",
            "model_size.encoder_width",
        ]
        assert (full["model_size"]["encoder_width"], wide["model_size"]["encoder_width"]) == (32, 64)


def test_thin_camera_changes_only_the_camera_and_the_roi_and_its_full_run_is_thins():
    for full, camera in _probe("thin_camera", "camera_full").values():
        _valid(camera, dataset="study_cpu_full")
        assert camera["data"]["camera"] is None and full["data"]["camera"] == {"scale": 0.5}
        assert (camera["model"]["in_size"], camera["model"]["out_size"]) == (128, 32)
        # its own dataset (a rendering is never read at another camera), the camera and the ROI side
        assert camera["data"]["root"] != full["data"]["root"]
        assert config_differences(camera, full) == [
            "data.camera",
            "data.name",
            "data.roi.in_size",
            "data.root",
            "eval.bop_dataset",
            "model.in_size",
            "model_size.in_size",
        ]


def test_thin_translation_changes_only_the_translation_fit_weight_and_its_full_runs_are_thins():
    names = [r.name for r in expand_study(_study("thin_translation"))]
    assert names == [
        f"{o}-{v}-s{s}" for o in ("fork", "knife") for v in ("full", "tfit", "tfit_tenth") for s in (0, 1, 2)
    ]
    runs = _runs("thin_translation", only=tuple(n for n in names if n.endswith("-s0")))
    thin = _runs("thin", only=("fork-full-s0", "knife-full-s0"))
    for obj in ("fork", "knife"):
        full = runs[f"{obj}-full-s0"]
        assert full == thin[f"{obj}-full-s0"] and full["loss"]["translation_fit"]["weight"] == 0.0
        for variant, weight in (("tfit", 1.0), ("tfit_tenth", 0.1)):
            cfg = runs[f"{obj}-{variant}-s0"]
            _valid(cfg)
            assert config_differences(cfg, full) == ["loss.translation_fit.weight"]
            assert cfg["loss"]["translation_fit"]["weight"] == weight


@pytest.mark.parametrize(
    "study, variant, source, key, full_value, value",
    [
        ("thin_depth", "relz", "thin_translation", ("loss", "pose", "depth"), "absolute", "relative"),
        ("thin_head", "mask", "thin_depth", ("model", "mask_attention"), "none", "concat"),
    ],
)
def test_a_one_change_study_changes_only_its_key_and_its_full_runs_are_an_earlier_studys(
    study, variant, source, key, full_value, value
):
    names = [r.name for r in expand_study(_study(study))]
    assert names == [f"{o}-{v}-s{s}" for o in ("fork", "knife") for v in ("full", variant) for s in (0, 1, 2)]
    runs = _runs(study, only=("fork-full-s0", f"fork-{variant}-s0", f"knife-{variant}-s0"))
    assert runs["fork-full-s0"] == _runs(source, only=("fork-full-s0",))["fork-full-s0"]
    assert functools.reduce(operator.getitem, key, runs["fork-full-s0"]) == full_value
    for obj in ("fork", "knife"):
        cfg = runs[f"{obj}-{variant}-s0"]
        _valid(cfg)
        assert functools.reduce(operator.getitem, key, cfg) == value
    assert config_differences(runs[f"fork-{variant}-s0"], runs["fork-full-s0"]) == [".".join(key)]
