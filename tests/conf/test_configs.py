"""The packaged Hydra tree: every file composes, model groups build the PPP-Net they name."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from omegaconf.errors import MissingMandatoryValue

import pppkit.conf
from pppkit.config import instantiate_config
from pppkit.models import PoseModel, PPPNet

CONF = Path(pppkit.conf.__file__).parent
#: conf/model entry -> (its branches, in order; whether it has the normals head); custom names a user's model
EXPECTED_MODELS = {
    "pppnet": (["polar", "physical"], True),
    "rgb": (["rgb"], False),
    "polar_rgb": (["polar"], False),
    "polar_rgb_normals": (["polar"], True),
    "concat": (["joint"], True),
}


def _names(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def _compose(config: str, overrides: list[str]):
    with initialize_config_module(config_module="pppkit.conf", version_base=None):
        return compose(config_name=config, overrides=overrides)


def test_every_model_config_is_known():
    assert set(_names("model")) == {*EXPECTED_MODELS, "custom"}


@pytest.mark.parametrize("name", sorted(EXPECTED_MODELS))
def test_model_group_builds_the_variant_it_names(name):
    cfg = _compose("train.yaml", [f"model={name}", "model/size=tiny"])
    kwargs = OmegaConf.to_container(cfg.model, resolve=True)
    branches, normals = EXPECTED_MODELS[name]
    assert [k for k, v in kwargs["branches"].items() if v is not None] == branches
    net = instantiate_config(kwargs).eval()
    assert isinstance(net, PPPNet) and list(net.encoders) == branches and net.predicts_normals == normals
    s, S = kwargs["out_size"], kwargs["in_size"]
    K_roi = torch.tensor([[[1.4 * S, 0.0, (S - 1) / 2], [0.0, 1.4 * S, (S - 1) / 2], [0.0, 0.0, 1.0]]])
    batch = {
        "quad": torch.rand(1, 4, 3, S, S),
        "eta": torch.tensor([1.5]),
        "coords2d": torch.rand(1, 2, s, s),
        "extents": torch.full((1, 3), 0.1),
        "K_roi": K_roi,
    }
    with torch.no_grad():
        out = net(batch)
    assert out.nocs.shape == (1, 3, s, s)
    assert (out.normals is None) == (not normals)


def test_custom_model_names_a_pose_model_of_ones_own():
    with pytest.raises(MissingMandatoryValue):
        _ = _compose("train.yaml", ["model=custom"]).model._target_
    cfg = _compose("train.yaml", ["model=custom", "model/size=tiny", "model._target_=pppkit.models.PoseModel"])
    net = instantiate_config(OmegaConf.to_container(cfg.model, resolve=True))
    assert type(net) is PoseModel and (net.in_size, net.out_size) == (cfg.model_size.in_size, cfg.model_size.out_size)


@pytest.mark.parametrize("experiment", _names("experiment"))
def test_every_experiment_composes_with_every_trainer(experiment):
    for trainer in _names("trainer"):
        cfg = _compose("train.yaml", [f"experiment={experiment}", f"trainer={trainer}"])
        resolved = OmegaConf.to_container(cfg, resolve=True)
        assert resolved["model"]["_target_"] == "pppkit.models.PPPNet"
        kept = [k for k, v in resolved["model"]["branches"].items() if v is not None]
        assert kept in [branches for branches, _ in EXPECTED_MODELS.values()]
        assert resolved["trainer"]["accelerator"] in ("cpu", "gpu", "cuda", "auto")


def test_size_groups_set_consistent_roi_sizes():
    for size in _names("model/size"):
        cfg = _compose("train.yaml", [f"model/size={size}"])
        sizes = (cfg.model_size.in_size, cfg.model_size.out_size)
        assert (cfg.model.in_size, cfg.model.out_size) == (cfg.data.roi.in_size, cfg.data.roi.out_size) == sizes, size
        assert cfg.model.in_size % cfg.model.out_size == 0, size
        ratio = cfg.model.in_size // cfg.model.out_size  # the decoder stops at a power-of-two fraction of the ROI
        assert ratio in (2, 4, 8, 16, 32), f"{size}: in_size / out_size = {ratio}"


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
