"""Mixed-precision, channels-last and compiled training of PPPNet: finite steps that learn, the layout kept, the bf16
guard, compiled steps equal to eager ones."""

from __future__ import annotations

import copy
import warnings
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import torch
from torch import nn

from pppkit.apps.compose import compose, model_config
from pppkit.config import instantiate_config
from pppkit.losses import GeometryLoss, PoseLoss
from pppkit.models import PPPNet, compile_for_training, pppnet


@cache
def _tiny_config() -> dict[str, Any]:
    return model_config("pppnet", ["model/size=tiny"])  # Hydra composes once for the module


def tiny(channels_last: bool = False) -> PPPNet:
    """A fresh tiny PPP-Net (weights from the current seed), NCHW unless ``channels_last``."""
    return instantiate_config({**_tiny_config(), "channels_last": channels_last})


def batch(B: int = 4, S: int = 64, s: int = 16) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    R = torch.linalg.qr(torch.randn(B, 3, 3, generator=g))[0]
    mask = (torch.rand(B, 1, s, s, generator=g) > 0.5).float()
    K = torch.tensor([[1.4 * S, 0.0, (S - 1) / 2], [0.0, 1.4 * S, (S - 1) / 2], [0.0, 0.0, 1.0]]).expand(B, 3, 3)
    return {
        "quad": torch.rand(B, 4, 3, S, S, generator=g),
        "eta": torch.full((B,), 1.5),
        "K_roi": K.clone(),
        "coords2d": torch.rand(B, 2, s, s, generator=g),
        "extents": torch.full((B, 3), 0.1),
        "mask": mask,
        "nocs": torch.rand(B, 3, s, s, generator=g) * mask,
        "normals": nn.functional.normalize(torch.randn(B, 3, s, s, generator=g), dim=1) * mask,
        "R_allo": R * torch.linalg.det(R).sign()[:, None, None],
        "site": torch.tensor([0.0, 0.0, 1.0]).expand(B, 3),
        "points": (torch.rand(B, 100, 3, generator=g) - 0.5) * 0.1,
    }


def loss_of(net: PPPNet, b: dict[str, torch.Tensor]) -> torch.Tensor:
    out = net(b)
    lp, _ = PoseLoss()(out.R_allo, b["R_allo"], out.site, b["site"], b["points"], b["extents"])
    lg, _ = GeometryLoss()(out.mask_logits, out.nocs, out.normals, b["mask"], b["nocs"], b["normals"])
    return lp + lg


def test_bf16_training_steps_are_finite_and_learn() -> None:
    torch.manual_seed(0)
    net = tiny(channels_last=True).train()
    before = [p.detach().clone() for p in net.parameters()]
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    b = batch(B=2)
    losses = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the emulated-bf16 note on CPUs without AVX512-BF16
        for _ in range(3):
            with torch.autocast("cpu", torch.bfloat16):
                loss = loss_of(net, b)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            grads = [p.grad for p in net.parameters() if p.grad is not None]
            assert len(grads) == len(before)
            assert all(torch.isfinite(g).all() for g in grads)
            opt.step()
            losses.append(float(loss.detach()))
    assert all(torch.isfinite(torch.tensor(losses)))
    assert all(p.dtype == torch.float32 for p in net.parameters())  # autocast: fp32 master weights
    assert sum(not torch.equal(a, p) for a, p in zip(before, net.parameters())) == len(before)
    assert losses[-1] < losses[0]


def conv_weights(net: nn.Module) -> list[torch.Tensor]:
    return [m.weight for m in net.modules() if isinstance(m, nn.Conv2d)]


def test_channels_last_holds_through_training_and_checkpoints(tmp_path: Path) -> None:
    """Every convolution computes in NHWC (no NCHW reorders), through a step and a weights_only reload."""
    torch.manual_seed(0)
    net = tiny(channels_last=True).train()
    outputs: list[bool] = []
    hooks = [
        m.register_forward_hook(lambda m, i, o: outputs.append(o.is_contiguous(memory_format=torch.channels_last)))
        for m in net.modules()
        if isinstance(m, nn.Conv2d)
    ]
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    loss_of(net, batch()).backward()
    opt.step()
    for h in hooks:
        h.remove()
    # inputs may come in NCHW (the priors, the quadruplet's slices); every output must be NHWC
    assert len(outputs) >= len(conv_weights(net)) and all(outputs)  # shared branches run more than once
    assert all(w.is_contiguous(memory_format=torch.channels_last) for w in conv_weights(net))
    assert all(w.grad.is_contiguous(memory_format=torch.channels_last) for w in conv_weights(net))

    torch.save(net.state_dict(), tmp_path / "w.pt")
    fresh = tiny(channels_last=True)
    fresh.load_state_dict(torch.load(tmp_path / "w.pt", weights_only=True))
    assert all(w.is_contiguous(memory_format=torch.channels_last) for w in conv_weights(fresh))
    nchw = tiny()  # and a channels-last checkpoint loads into the NCHW model
    nchw.load_state_dict(torch.load(tmp_path / "w.pt", weights_only=True))
    assert all(w.is_contiguous() for w in conv_weights(nchw))


def test_channels_last_computes_the_same_step() -> None:
    b = batch()
    grads = []
    for channels_last in (False, True):
        torch.manual_seed(0)
        net = tiny(channels_last=channels_last).train()
        loss_of(net, b).backward()
        grads.append(torch.cat([p.grad.flatten() for p in net.parameters()]))
    # the same math in another summation order: equal to float32 rounding
    assert float((grads[1] - grads[0]).norm() / grads[0].norm()) < 2e-3  # bf16 differs by ~1e-2


@pytest.mark.parametrize("native", [False, True])
def test_bf16_autocast_warns_where_bf16_is_emulated(monkeypatch: pytest.MonkeyPatch, native: bool) -> None:
    """The slowdown's cause: bfloat16 autocast on a CPU without bf16 instructions (oneDNN emulates it)."""
    monkeypatch.setattr(pppnet, "cpu_has_native_bf16", lambda: native)
    net = tiny().eval()
    b = batch(B=1)
    with warnings.catch_warnings(record=True) as caught, torch.no_grad(), torch.autocast("cpu", torch.bfloat16):
        warnings.simplefilter("always")
        net(b)
    emulated = [w for w in caught if "emulates bfloat16" in str(w.message)]
    assert len(emulated) == (0 if native else 1)


def test_training_config_defaults_to_channels_last() -> None:
    assert compose("train").model.channels_last is True


@pytest.mark.slow
def test_compiled_training_steps_match_eager() -> None:
    """Three Adam steps of the tiny PPPNet: compiled (network and losses) against eager, same start."""
    torch.manual_seed(0)
    eager = tiny(channels_last=True).train()
    compiled = copy.deepcopy(eager)
    pose, geometry = PoseLoss(), GeometryLoss()
    compile_for_training(compiled, pose, geometry)
    b = batch(B=2)
    losses: dict[str, list[float]] = {"eager": [], "compiled": []}
    for name, net in (("eager", eager), ("compiled", compiled)):
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        for _ in range(3):
            out = net(b)
            lp, _ = pose(out.R_allo, b["R_allo"], out.site, b["site"], b["points"], b["extents"])
            lg, _ = geometry(out.mask_logits, out.nocs, out.normals, b["mask"], b["nocs"], b["normals"])
            loss = lp + lg
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses[name].append(float(loss))
    torch.testing.assert_close(torch.tensor(losses["compiled"]), torch.tensor(losses["eager"]), rtol=1e-3, atol=1e-4)
    # Adam divides by sqrt(v): a near-zero gradient's rounding (fused kernels reassociate sums)
    # can move a weight by up to lr per step either way: the two runs agree to 2 · steps · lr
    for pe, pc in zip(eager.parameters(), compiled.parameters()):
        torch.testing.assert_close(pc, pe, rtol=0, atol=2 * 3 * 1e-3)
    assert compiled._compiled_call_impl is not None and list(compiled.state_dict()) == list(eager.state_dict())


@pytest.mark.slow
def test_pppnet_traces_as_one_graph() -> None:
    """No graph break (a data-dependent check would split the compiled step into several graphs)."""
    net = tiny(channels_last=True).train()
    b = batch(B=2)
    explained = torch._dynamo.explain(net)(b)
    assert explained.graph_count == 1 and explained.graph_break_count == 0, explained.break_reasons
