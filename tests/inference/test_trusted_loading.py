"""Loading stays safe: a checkpoint's model config instantiates only pppkit's callables and trusted modules."""

from __future__ import annotations

import pytest
import torch

from pppkit.apps.compose import model_config
from pppkit.config import UntrustedTargetError, config_differences, instantiate_trusted
from pppkit.inference import CheckpointError, load_checkpoint, net_from_checkpoint


def _save(path, model_cfg, state=None):
    torch.save({"state_dict": state or {}, "hyper_parameters": {"model": model_cfg}}, path)
    return load_checkpoint(path)  # weights_only=True: plain data only


def test_a_crafted_checkpoint_cannot_run_code(tmp_path):
    marker = tmp_path / "pwned"
    ckpt = _save(tmp_path / "evil.ckpt", {"_target_": "os.system", "command": f"touch {marker}"})
    with pytest.raises(UntrustedTargetError, match=r"refusing to instantiate os\.system .*trust=\['os'\]"):
        net_from_checkpoint(ckpt)
    assert not marker.exists()


def test_a_target_hidden_in_a_nested_block_is_refused_too(tmp_path):
    cfg = model_config("pppnet", ["model/size=tiny"])
    cfg["branches"]["physical"]["encoder"] = {"_target_": "subprocess.call", "_partial_": True, "args": ["true"]}
    with pytest.raises(UntrustedTargetError, match=r"subprocess\.call \(at branches\.physical\.encoder\)"):
        net_from_checkpoint(_save(tmp_path / "nested.ckpt", cfg))
    with pytest.raises(UntrustedTargetError, match=r"builtins\.eval"):
        instantiate_trusted({"_target_": "pppkit.models.PPPNet", "x": [{"_target_": "builtins.eval", "_args_": ["1"]}]})


def test_a_trusted_module_is_instantiated_and_a_prefix_is_not_a_module():
    assert instantiate_trusted({"_target_": "collections.OrderedDict"}, trust=["collections"]) == {}
    with pytest.raises(UntrustedTargetError):
        instantiate_trusted({"_target_": "collectionsx.OrderedDict"}, trust=["collections"])
    with pytest.raises(ValueError, match="interpolations at width"):
        instantiate_trusted({"_target_": "pppkit.geometry.RoiConfig", "width": "${oc.env:HOME}"})


def test_weights_for_another_model_fail_in_one_line(tmp_path):
    tiny = model_config("pppnet", ["model/size=tiny"])
    rgb = model_config("rgb", ["model/size=tiny"])
    state = {f"net.{k}": v for k, v in instantiate_trusted(tiny).state_dict().items()}
    with pytest.raises(CheckpointError) as err:
        net_from_checkpoint(_save(tmp_path / "other.ckpt", rgb, state))
    message = str(err.value)
    assert "\n" not in message and len(message) < 400, message
    assert "missing" in message and "unexpected" in message and "another model or size" in message
    assert "branches.physical" in " ".join(config_differences(tiny, rgb))
