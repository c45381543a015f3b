"""The study matrix: expansion into named runs, each run's train overrides, and the presets' compositions."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module

from pppkit.study import StudyRun, expand_study, merge_overrides, train_overrides
from pppkit.study.job import check_launchable, command_line_train_overrides, find_run
from pppkit.study.resolvers import register_resolvers, study_runs

register_resolvers()


def _study(name: str, *overrides: str):
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        return compose("study", [f"study={name}", *overrides], return_hydra_config=True)


def test_expansion_order_names_and_overrides():
    study = {"objects": ["cup", "fork"], "variants": {"rgb": ["model=rgb"], "full": None}, "seeds": [0, 3]}
    runs = expand_study(study)
    assert [r.name for r in runs] == [
        "cup-rgb-s0",
        "cup-rgb-s3",
        "cup-full-s0",
        "cup-full-s3",
        "fork-rgb-s0",
        "fork-rgb-s3",
        "fork-full-s0",
        "fork-full-s3",
    ]
    assert runs[1] == StudyRun("cup", "rgb", 3, ("model=rgb",)) and runs[2].overrides == ()
    assert study_runs(study) == ",".join(r.name for r in runs)


@pytest.mark.parametrize(
    ("study", "match"),
    [
        ({"objects": [], "variants": {"a": []}, "seeds": [0]}, "objects"),
        ({"objects": "cup", "variants": {"a": []}, "seeds": [0]}, "objects"),
        ({"objects": ["cup"], "variants": {}, "seeds": [0]}, "variants"),
        ({"objects": ["cup"], "variants": {"polar-rgb": []}, "seeds": [0]}, "variants"),
        ({"objects": ["cup", "cup"], "variants": {"a": []}, "seeds": [0]}, "twice"),
        ({"objects": ["cup"], "variants": {"a": []}, "seeds": [0, 0]}, "twice"),
        ({"objects": ["cup"], "variants": {"a": "model=rgb"}, "seeds": [0]}, "variants.a"),
        ({"objects": ["cup"], "variants": {"a": []}, "seeds": 0}, "seeds"),
    ],
)
def test_malformed_studies_are_refused(study, match):
    with pytest.raises(ValueError, match=match):
        expand_study(study)


def test_presets_declare_the_issue_matrix():
    core = expand_study(_study("core").study)
    assert len(core) == 16 and {r.object for r in core} == {"cup", "fork", "knife", "bottle"}
    assert {r.variant for r in core} == {"rgb", "full"} and {r.seed for r in core} == {0, 1}
    extended = expand_study(_study("extended").study)
    assert (
        len(extended) == 10 and {r.object for r in extended} == {"fork", "bottle"} and {r.seed for r in extended} == {0}
    )
    assert {r.variant for r in extended} == {"polar_rgb", "polar_rgb_normals", "concat", "orthographic", "eta15"}
    tiny = _study("tiny")
    assert len(expand_study(tiny.study)) == 2
    assert tiny.hydra.sweeper.params.run == "can-rgb-s0,can-full-s0" and str(tiny.hydra.mode) == "RunMode.MULTIRUN"
    assert str(_study("tiny", "aggregate_only=true").hydra.mode) == "RunMode.RUN"


def test_train_overrides_order_merge_and_clash():
    study = {"recipes": {"demo": ["model/size=small", "trainer.max_steps=1500"]}, "overrides": ["data.num_workers=0"]}
    run = StudyRun("fork", "concat", 1, ("model=concat",))
    assert train_overrides(run, study, "demo", ["trainer.max_steps=3", "trainer=ddp"]) == [
        "experiment=demo",
        "model/size=small",
        "data.num_workers=0",
        "trainer.max_steps=3",
        "trainer=ddp",
        "model=concat",
        "data.objects=[fork]",
        "seed=1",
    ]
    with pytest.raises(ValueError, match="recipe for experiment=paper"):
        train_overrides(run, study, "paper")
    with pytest.raises(ValueError, match="sets per run"):
        train_overrides(run, study, "demo", ["model=rgb"])
    with pytest.raises(ValueError, match="sets per run"):
        train_overrides(run, study, "demo", ["seed=5"])
    assert merge_overrides(["a=1", "+b=2"], ["b=3"]) == ["a=1", "b=3"]


def test_command_line_keeps_train_keys_only_and_find_run():
    task = [
        "study=core",
        "+study.x=1",
        "run=cup-rgb-s0",
        "aggregate_only=false",
        "experiment=paper",
        "trainer=ddp",
        "model/size=cpu",
        "data.num_workers=4",
    ]
    assert command_line_train_overrides(task) == ["trainer=ddp", "model/size=cpu", "data.num_workers=4"]
    study = _study("core").study
    assert find_run(study, "knife-full-s1") == StudyRun("knife", "full", 1, ())
    with pytest.raises(ValueError, match="not a run of study 'core'"):
        find_run(study, "teapot-full-s0")


def _run_config(study_name: str, run_name: str, experiment: str, *command_line: str):
    study = _study(study_name).study
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        return compose("train", train_overrides(find_run(study, run_name), study, experiment, list(command_line)))


def _encoders(cfg) -> list[str]:
    """The branches (one encoder each) a composed model config keeps, in order."""
    return [name for name, branch in cfg.model.branches.items() if branch is not None]


def test_cpu_and_paper_recipes_compose_what_they_say():
    cpu = _run_config("core", "fork-rgb-s1", "demo")
    assert (_encoders(cpu), cpu.model.priors, cpu.model.heads.normals) == (["rgb"], None, False)
    assert (cpu.model.in_size, cpu.model_size.encoder_depth, cpu.model_size.encoder_width) == (64, 18, 32)
    assert cpu.model.branches.rgb.encoder.width == 32  # the size reaches the encoder block
    assert (cpu.trainer.max_steps, cpu.data.batch_size, cpu.seed, list(cpu.data.objects)) == (1500, 16, 1, ["fork"])
    assert (cpu.data.render.train_fraction, cpu.data.name, cpu.optim._target_, cpu.teacher.steps) == (
        0.1,
        "study_cpu",
        "torch.optim.AdamW",
        300,
    )
    paper = _run_config("core", "fork-full-s0", "paper")
    assert (_encoders(paper), paper.model.heads.normals) == (["polar", "physical"], True)
    assert (paper.model.in_size, paper.model_size.encoder_depth, paper.trainer.accelerator) == (256, 34, "gpu")
    assert (paper.trainer.max_epochs, paper.optim._target_, paper.data.name, paper.data.render.train_fraction) == (
        200,
        "torch.optim.Adam",
        "study_paper",
        0.1,
    )
    # the same data for every variant and seed of an object
    for run in ("fork-full-s0", "fork-rgb-s1"):
        assert _run_config("core", run, "demo").data == cpu.data
    ortho = _run_config("extended", "bottle-orthographic-s0", "demo")
    assert (
        ortho.model.priors.projection == "orthographic"
        and ortho.data == _run_config("core", "bottle-full-s0", "demo").data
    )
    eta = _run_config("extended", "fork-eta15-s0", "demo")
    assert eta.data.etas == 1.5 and _encoders(eta) == ["polar", "physical"] and eta.model.heads.normals
    assert _encoders(_run_config("extended", "fork-concat-s0", "demo")) == ["joint"]


def test_ddp_that_would_rerun_the_command_is_refused():
    check_launchable({"strategy": "ddp_spawn", "devices": 2}, {})
    check_launchable({"strategy": "ddp", "devices": 1}, {})
    check_launchable({"strategy": "ddp", "devices": 4}, {"SLURM_NTASKS": "4"})
    with pytest.raises(ValueError, match="ddp_spawn"):
        check_launchable({"strategy": "ddp", "devices": -1}, {})
