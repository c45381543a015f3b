"""Overfit: PPPNet + the paper's losses on a few fixed batches — the loss falls ≥ 90 %, so does the pose error."""

from __future__ import annotations

import math

import pytest
import torch

from pppkit.apps.compose import compose_model
from pppkit.geometry import egocentric_to_allocentric, site_encode
from pppkit.losses import GeometryLoss, PoseLoss
from pppkit.polar import render_polarisation, view_directions

S, s = 32, 8


def random_rotations(n: int, g: torch.Generator) -> torch.Tensor:
    q = torch.randn(n, 4, generator=g)
    w, x, y, z = (q / q.norm(dim=1, keepdim=True)).unbind(1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        1,
    ).view(n, 3, 3)


def make_batch(B: int, seed: int) -> dict[str, torch.Tensor]:
    """ROIs of a sphere-like blob rendered with the polarisation forward model; pose targets consistent with K."""
    g = torch.Generator().manual_seed(seed)
    f = 30.0
    K_roi = torch.tensor([[f, 0, (S - 1) / 2], [0, f, (S - 1) / 2], [0, 0, 1]]).expand(B, 3, 3).clone()
    rays = view_directions(K_roi, S, S)
    radius = 0.08 + 0.02 * torch.rand(B, 1, 1, 1, generator=g)
    centre = torch.cat([0.04 * (torch.rand(B, 2, generator=g) - 0.5), 0.3 + 0.05 * torch.rand(B, 1, generator=g)], 1)
    c = centre.view(B, 3, 1, 1)
    b = (rays * c).sum(1, keepdim=True)
    disc = b**2 - (c.pow(2).sum(1, keepdim=True) - radius**2)
    hit = (disc > 0).float()
    point = rays * (b - disc.clamp_min(0).sqrt())
    normals = torch.where(hit.bool(), (point - c) / radius, torch.zeros(()))
    R = random_rotations(B, g)
    extents = (2 * radius.view(B, 1)).expand(B, 3)
    model_point = torch.einsum("bji,bjhw->bihw", R, point - c)  # R^T (p - t): model-frame coordinates
    nocs_full = (model_point / extents.view(B, 3, 1, 1) + 0.5).clamp(0, 1) * hit
    # A sphere looks the same in every orientation: paint it with its NOCS so the image shows the rotation.
    albedo = 0.2 + 0.7 * nocs_full
    background = 0.2 * torch.rand(B, 3, S, S, generator=g)
    quad = render_polarisation(
        torch.where(hit.bool(), normals, -rays),
        rays,
        1.5,
        albedo * hit + background * (1 - hit),
        0.3 * hit.expand(B, 3, S, S),
    )

    def down(x: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.interpolate(x, size=(s, s), mode="nearest")

    roi_center = torch.full((B, 2), (S - 1) / 2)
    roi_size = torch.full((B,), float(S))
    return {
        "quad": quad,
        "eta": torch.full((B,), 1.5),
        "K_roi": K_roi,
        "extents": extents,
        "coords2d": torch.stack(torch.meshgrid(torch.linspace(0, 1, s), torch.linspace(0, 1, s), indexing="xy")).expand(
            B, 2, s, s
        ),
        "mask": down(hit),
        "nocs": down(nocs_full),
        "normals": down(normals),
        "R_allo": egocentric_to_allocentric(R, centre),
        "site": site_encode(centre, K_roi, roi_center, roi_size, s),
        "points": (torch.rand(B, 64, 3, generator=g) - 0.5) * extents[:, None],
    }


def rotation_error_deg(R_pred: torch.Tensor, R_gt: torch.Tensor) -> torch.Tensor:
    cos = ((R_pred.transpose(1, 2) @ R_gt).diagonal(dim1=1, dim2=2).sum(1) - 1) / 2
    return torch.rad2deg(torch.acos(cos.clamp(-1, 1)))


def run_overfit(model: str, steps: int, batches: int, B: int = 4, lr: float = 2e-3) -> dict[str, float]:
    torch.manual_seed(0)
    net = compose_model(
        model,
        [
            "model/size=tiny",
            "model_size.decoder_width=32",
            f"model_size.in_size={S}",
            f"model_size.out_size={s}",
            "model_size.pnp.hidden=64",
            "++model.pnp.num_convs=2",
            "model_size.pnp.fc_dims=[128,64]",
            "model_size.pnp.num_groups=8",
            "model.channels_last=false",
        ],
    )
    data = [make_batch(B, seed) for seed in range(batches)]
    pose_loss, geo_loss = PoseLoss(), GeometryLoss(mask_kind="bce")
    opt = torch.optim.Adam(net.parameters(), lr=lr, fused=True)  # fused: the Adam step dominates at these sizes

    def step(batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        out = net(batch)
        lp, _ = pose_loss(out.R_allo, batch["R_allo"], out.site, batch["site"], batch["points"], batch["extents"])
        lg, _ = geo_loss(out.mask_logits, out.nocs, out.normals, batch["mask"], batch["nocs"], batch["normals"])
        return lp + lg, rotation_error_deg(out.R_allo, batch["R_allo"]).mean(), (out.site - batch["site"]).abs().mean()

    def evaluate() -> tuple[float, float, float]:
        with torch.no_grad():  # train-mode BN (batch statistics), as during the steps
            vals = [step(b) for b in data]
        return tuple(float(sum(v[i] for v in vals) / len(vals)) for i in range(3))

    loss0, rot0, site0 = evaluate()
    for i in range(steps):
        loss, _, _ = step(data[i % batches])
        opt.zero_grad()
        loss.backward()
        opt.step()
    loss1, rot1, site1 = evaluate()
    return {"loss0": loss0, "loss1": loss1, "rot0": rot0, "rot1": rot1, "site0": site0, "site1": site1}


@pytest.mark.slow  # 140 steps of the full model: over 30 s on 2 cores
def test_overfit_full_model():
    # one fixed batch of 4 ROIs; the tests below use two batches
    r = run_overfit("pppnet", steps=140, batches=1)
    assert math.isfinite(r["loss1"])
    assert r["loss1"] <= 0.1 * r["loss0"], r
    assert r["rot1"] < 0.5 * r["rot0"], r
    assert r["site1"] < 0.5 * r["site0"], r


@pytest.mark.slow
@pytest.mark.timeout(1200)  # 300 steps of each variant: minutes, above the 300 s default
@pytest.mark.parametrize("model", ["pppnet", "rgb", "polar_rgb", "polar_rgb_normals"])
def test_overfit_two_batches_every_variant(model):
    r = run_overfit(model, steps=300, batches=2)
    assert r["loss1"] <= 0.1 * r["loss0"], r
    assert r["rot1"] < 0.5 * r["rot0"], r
