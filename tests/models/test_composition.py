"""PPP-Net composed by Hydra from its blocks: the variants keep the weights and outputs they had as one class.

``data/variants_reference.npz`` holds, for each variant at the tiny size built with seed 0, the
parameter count and the outputs on fixed inputs, as the single-class ``PPPNet(variant=...)``
produced them before the composition moved into ``conf/model/*.yaml``
(regenerate: docs/models.md, "Pinned variants").
"""

from pathlib import Path

import numpy as np
import pytest
import torch

from pppkit.apps.compose import compose, compose_model, model_config
from pppkit.config import instantiate_trusted
from pppkit.geometry import roi_intrinsics
from pppkit.models import PoseModel, PPPNet

REFERENCE = np.load(Path(__file__).parent / "data" / "variants_reference.npz")
VARIANTS = ("pppnet", "rgb", "polar_rgb", "polar_rgb_normals", "concat")


def _batch() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(1)
    quad = torch.rand(2, 4, 3, 64, 64, generator=g)
    coords2d = torch.rand(2, 2, 16, 16, generator=g) * 2 - 1
    K = torch.tensor([[351.45, 0.0, 303.65], [0.0, 351.48, 251.42], [0.0, 0.0, 1.0]]).expand(2, 3, 3)
    K_roi = roi_intrinsics(K, torch.tensor([[300.0, 250.0], [200.0, 180.0]]), torch.tensor([120.0, 90.0]), 64)
    extents = torch.tensor([[0.1, 0.08, 0.05], [0.2, 0.1, 0.1]])
    return {"quad": quad, "eta": torch.tensor([1.5, 2.75]), "coords2d": coords2d, "extents": extents, "K_roi": K_roi}


@pytest.mark.parametrize("variant", VARIANTS)
def test_variant_keeps_its_parameters_and_outputs(variant: str) -> None:
    torch.manual_seed(0)
    net = compose_model(variant, ["model/size=tiny"]).eval()
    assert isinstance(net, PPPNet) and isinstance(net, PoseModel)
    assert sum(p.numel() for p in net.parameters()) == int(REFERENCE[f"{variant}/num_params"])
    with torch.no_grad():
        out = net(_batch())
    for field in ("mask_logits", "normals", "nocs", "rot6d", "site"):
        key = f"{variant}/{field}"
        got = getattr(out, field)
        if key not in REFERENCE:
            assert got is None, f"{variant} predicts {field}, which it did not"
            continue
        # tolerance, not equality: another CPU rounds the convolutions' last bits differently
        torch.testing.assert_close(got, torch.as_tensor(REFERENCE[key]), rtol=1e-4, atol=1e-4)


def test_what_each_variant_predicts() -> None:
    kinds = {v: compose_model(v, ["model/size=tiny"]) for v in VARIANTS}
    assert {v: (n.predicts_normals, n.priors is not None, sorted(n.encoders)) for v, n in kinds.items()} == {
        "pppnet": (True, True, ["physical", "polar"]),
        "rgb": (False, False, ["rgb"]),
        "polar_rgb": (False, True, ["polar"]),
        "polar_rgb_normals": (True, True, ["polar"]),
        "concat": (True, True, ["joint"]),
    }


def test_one_block_swapped_by_an_override() -> None:
    cfg = model_config("pppnet", ["model/size=tiny", "model.branches.physical.encoder.width=16"])
    net = instantiate_trusted(cfg)
    assert net.encoders["physical"].width == 16 and net.encoders["polar"].width == 64
    assert net.decoder.top[0].in_channels == 8 * 64 + 8 * 16  # the decoder follows the encoders' channels


def test_sizes_reach_every_block() -> None:
    cfg = compose("train", ["model/size=small"])
    assert (cfg.model.in_size, cfg.model.out_size, cfg.model.decoder.width, cfg.model.pnp.hidden) == (64, 16, 64, 64)
    assert cfg.model.branches.physical.encoder.depth == 18
    assert (cfg.data.roi.in_size, cfg.data.roi.out_size) == (64, 16)


def test_a_branch_that_does_not_fit_is_refused_by_key() -> None:
    cfg = model_config("pppnet", ["model/size=tiny", "model.priors=null"])
    with pytest.raises(ValueError, match=r"branches\.polar\.fusion \(PolarFusion\) reads the priors"):
        instantiate_trusted(cfg)
    cfg = model_config("pppnet", ["model/size=tiny", "model.priors.per_channel=true"])
    with pytest.raises(ValueError, match=r"branches\.polar\.fusion\.polar_channels must be 3"):
        instantiate_trusted(cfg)
