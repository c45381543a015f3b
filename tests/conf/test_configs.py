"""The packaged Hydra tree: every file composes, model groups build the PPP-Net they name."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from omegaconf.errors import MissingMandatoryValue

import pppkit.conf
from pppkit.models import PPPNet

CONF = Path(pppkit.conf.__file__).parent
EXPECTED_MODELS = {
    "pppnet": ("full", "dual"),
    "rgb": ("rgb", "dual"),
    "polar_rgb": ("polar_rgb", "dual"),
    "polar_rgb_normals": ("polar_rgb_normals", "dual"),
    "concat": ("full", "concat"),
}


def _names(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def _compose(config: str, overrides: list[str]):
    with initialize_config_module(config_module="pppkit.conf", version_base=None):
        return compose(config_name=config, overrides=overrides)


def test_every_model_config_is_known():
    assert set(_names("model")) == set(EXPECTED_MODELS)


@pytest.mark.parametrize("name", sorted(EXPECTED_MODELS))
def test_model_group_builds_the_variant_it_names(name):
    cfg = _compose("train.yaml", [f"model={name}", "model/size=tiny"])
    kwargs = OmegaConf.to_container(cfg.model, resolve=True)
    assert (kwargs["variant"], kwargs["fusion"]) == EXPECTED_MODELS[name]
    net = PPPNet(**kwargs).eval()
    s, S = kwargs["out_size"], kwargs["in_size"]
    with torch.no_grad():
        out = net(torch.rand(1, 4, 3, S, S), torch.tensor([1.5]), torch.rand(1, 2, s, s), torch.full((1, 3), 0.1))
    assert out.nocs.shape == (1, 3, s, s)
    assert (out.normals is None) == (kwargs["variant"] in ("rgb", "polar_rgb"))


@pytest.mark.parametrize("experiment", _names("experiment"))
def test_every_experiment_composes_with_every_trainer(experiment):
    for trainer in _names("trainer"):
        cfg = _compose("train.yaml", [f"experiment={experiment}", f"trainer={trainer}"])
        resolved = OmegaConf.to_container(cfg, resolve=True)
        assert resolved["model"]["variant"] in ("full", "rgb", "polar_rgb", "polar_rgb_normals")
        assert resolved["trainer"]["accelerator"] in ("cpu", "gpu", "cuda", "auto")


def test_size_groups_set_consistent_roi_sizes():
    for size in _names("model/size"):
        cfg = _compose("train.yaml", [f"model/size={size}"])
        assert cfg.model.in_size % cfg.model.out_size == 0, size
        assert cfg.model.in_size // cfg.model.out_size == 4, f"{size}: PPP-Net's decoder outputs 1/4 of the ROI"


def test_eval_needs_a_checkpoint_and_render_composes():
    with pytest.raises(MissingMandatoryValue):
        _ = _compose("eval.yaml", []).ckpt
    cfg = _compose("render.yaml", ["data.objects=[cup,can]"])
    assert list(cfg.data.objects) == ["cup", "can"]
    for data in _names("data"):
        assert _compose("train.yaml", [f"data={data}"]).data is not None


def test_top_level_conf_is_the_packaged_hydra_tree():
    from pathlib import Path

    import pppkit

    root = Path(__file__).parents[2]
    top = root / "conf" / "train.yaml"
    assert top.is_file(), "conf/train.yaml must exist at the repository's top level"
    assert (
        top.resolve() == (Path(pppkit.__file__).parent / "conf" / "train.yaml").resolve()
    )  # one tree, shipped in the wheel
