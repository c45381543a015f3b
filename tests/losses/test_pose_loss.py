"""point_matching_loss, center_depth_loss, PoseLoss: hand values, symmetry invariance, gradients."""

import math

import pytest
import torch

import pppkit.losses.pose as pose_mod
from pppkit.geometry import pad_symmetries, site_decode, site_encode, symmetry_transforms
from pppkit.losses import PoseLoss, center_depth_loss, point_matching_loss

D = torch.float64
FLIP_X = [1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
CYLINDER = {"symmetries_discrete": [FLIP_X], "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}


def _random_rotations(n, gen):
    q = torch.randn(n, 4, generator=gen, dtype=D)
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        -1,
    ).reshape(n, 3, 3)


@pytest.fixture
def gen():
    return torch.Generator().manual_seed(0)


def _brute_force(R_pred, R_gt, points, sym_R, extents):
    """Per-sample, per-symmetry loop: the definition written out."""
    out = []
    for b in range(R_pred.shape[0]):
        costs = [((points[b] @ R_pred[b].T) - (points[b] @ (R_gt[b] @ S).T)).abs().sum(-1).mean() for S in sym_R[b]]
        out.append(min(costs) / extents[b].max())
    return torch.stack(out).mean()


def test_hand_value_cube_corners():
    # Cube corners ±a, 90° about z: every corner moves by (x+y, y-x, 0) -> L1 = 2a (|x+y| + |y-x| = 2a).
    a = 0.05
    pts = torch.tensor([[sx, sy, sz] for sx in (-a, a) for sy in (-a, a) for sz in (-a, a)], dtype=D)[None]
    Rz = torch.tensor([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]], dtype=D)
    extents = torch.full((1, 3), 2 * a, dtype=D)
    assert torch.isclose(
        point_matching_loss(Rz, torch.eye(3, dtype=D)[None], pts, extents=extents), torch.tensor(1.0, dtype=D)
    )
    # The cube is symmetric under Rz: with that symmetry the loss vanishes.
    sym = torch.stack([torch.eye(3, dtype=D), Rz[0]])[None]
    assert point_matching_loss(Rz, torch.eye(3, dtype=D)[None], pts, sym, extents=extents) == 0


def test_symmetric_loss_is_invariant_to_equivalent_ground_truth(gen):
    B, P = 2, 50
    sym_R, _ = pad_symmetries([symmetry_transforms(CYLINDER, dtype=D)] * B)
    pts = torch.randn(B, P, 3, generator=gen, dtype=D) * 0.05
    R_pred, R_gt = _random_rotations(B, gen), _random_rotations(B, gen)
    base = point_matching_loss(R_pred, R_gt, pts, sym_R)
    for k in (1, 100, 315, 400, 629):  # continuous, flipped and both
        other = point_matching_loss(R_pred, R_gt @ sym_R[:, k], pts, sym_R)
        assert torch.isclose(other, base, rtol=1e-10)
    assert torch.isclose(base, _brute_force(R_pred, R_gt, pts, sym_R, pts.amax(1) - pts.amin(1)), rtol=1e-12)


def test_asymmetric_equals_plain_and_padding_is_harmless(gen):
    B, P = 3, 100
    pts = torch.randn(B, P, 3, generator=gen, dtype=D)
    R_pred, R_gt = _random_rotations(B, gen), _random_rotations(B, gen)
    ext = torch.rand(B, 3, generator=gen, dtype=D) + 0.5
    plain = point_matching_loss(R_pred, R_gt, pts, extents=ext)
    identity_only = torch.eye(3, dtype=D).expand(B, 5, 3, 3)  # identity padded to M = 5
    assert torch.equal(point_matching_loss(R_pred, R_gt, pts, identity_only, extents=ext), plain)
    per_sample = ((pts @ R_pred.transpose(1, 2)) - (pts @ R_gt.transpose(1, 2))).abs().sum(-1).mean(-1) / ext.amax(-1)
    assert torch.isclose(plain, per_sample.mean())


def test_normalisation_by_max_extent(gen):
    pts = torch.randn(2, 50, 3, generator=gen, dtype=D)
    R_pred, R_gt = _random_rotations(2, gen), _random_rotations(2, gen)
    ext = torch.tensor([[1.0, 2.0, 0.5], [0.3, 0.2, 0.1]], dtype=D)
    a = point_matching_loss(R_pred, R_gt, pts, extents=ext)
    b = point_matching_loss(R_pred, R_gt, 10 * pts, extents=10 * ext)
    assert torch.isclose(a, b)


def test_translation_inclusive_variant():
    pts = torch.tensor([[[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]]], dtype=D)
    I = torch.eye(3, dtype=D)[None]
    t_gt = torch.tensor([[0.0, 0.0, 0.5]], dtype=D)
    loss = point_matching_loss(
        I,
        I,
        pts,
        extents=torch.tensor([[0.2, 0.1, 0.1]], dtype=D),
        t_pred=t_gt + torch.tensor([[0.01, -0.02, 0.0]], dtype=D),
        t_gt=t_gt,
    )
    assert torch.isclose(loss, torch.tensor(0.03 / 0.2, dtype=D))
    with pytest.raises(ValueError, match="together"):
        point_matching_loss(I, I, pts, t_pred=t_gt)


def test_translation_inclusive_with_symmetry_offsets(gen):
    # Discrete symmetry with an offset: 180° about z around the line x = 10 mm.
    info = {"symmetries_discrete": [[-1, 0, 0, 20.0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]}
    R_s, t_s = symmetry_transforms(info, dtype=D)
    sym_R, sym_t = pad_symmetries([(R_s, t_s)] * 2)
    pts = torch.randn(2, 80, 3, generator=gen, dtype=D) * 0.03
    R_pred, R_gt = _random_rotations(2, gen), _random_rotations(2, gen)
    t_pred, t_gt = torch.randn(2, 3, generator=gen, dtype=D), torch.randn(2, 3, generator=gen, dtype=D)
    base = point_matching_loss(R_pred, R_gt, pts, sym_R, t_pred=t_pred, t_gt=t_gt, sym_t=sym_t)
    # Equivalent ground truth (R S, R s + t) gives the same loss; the set is a group of order 2.
    R_eq = R_gt @ sym_R[:, 1]
    t_eq = t_gt + (R_gt @ sym_t[:, 1, :, None])[..., 0]
    assert torch.isclose(
        point_matching_loss(R_pred, R_eq, pts, sym_R, t_pred=t_pred, t_gt=t_eq, sym_t=sym_t), base, rtol=1e-10
    )


def test_chunking_does_not_change_the_result(gen, monkeypatch):
    B = 3
    sym_R, _ = pad_symmetries([symmetry_transforms(CYLINDER, 0.1, dtype=D)] * B)
    pts = torch.randn(B, 40, 3, generator=gen, dtype=D)
    R_pred, R_gt = _random_rotations(B, gen), _random_rotations(B, gen)
    full = point_matching_loss(R_pred, R_gt, pts, sym_R)
    monkeypatch.setattr(pose_mod, "_CHUNK_ELEMENTS", 7)
    assert torch.equal(point_matching_loss(R_pred, R_gt, pts, sym_R), full)


def test_gradients_finite_and_gradcheck(gen):
    B = 2
    sym_R, _ = pad_symmetries([symmetry_transforms(CYLINDER, 1.0, dtype=D)] * B)
    pts = torch.randn(B, 10, 3, generator=gen, dtype=D)
    R_gt = _random_rotations(B, gen)
    R_pred = _random_rotations(B, gen).requires_grad_()
    assert torch.autograd.gradcheck(lambda R: point_matching_loss(R, R_gt, pts, sym_R), (R_pred,))
    # At the exact optimum (|0| in the L1) and with translation the gradient stays finite.
    R_exact = R_gt.clone().requires_grad_()
    t = torch.zeros(B, 3, dtype=D, requires_grad=True)
    point_matching_loss(R_exact, R_gt, pts, sym_R, t_pred=t, t_gt=torch.zeros(B, 3, dtype=D)).backward()
    assert torch.isfinite(R_exact.grad).all() and torch.isfinite(t.grad).all()


def test_shape_errors():
    I = torch.eye(3)[None]
    with pytest.raises(ValueError, match="points"):
        point_matching_loss(I, I, torch.zeros(1, 5, 2))
    with pytest.raises(ValueError, match="sym_R"):
        point_matching_loss(I, I, torch.zeros(1, 5, 3), torch.eye(3)[None])
    with pytest.raises(TypeError, match="R_gt"):
        point_matching_loss(I, [[1.0]], torch.zeros(1, 5, 3))


def test_center_depth_loss_and_pose_loss(gen):
    site_gt = torch.tensor([[0.1, -0.1, 2.0], [0.0, 0.0, 1.0]])
    site_pred = site_gt + torch.tensor([[0.1, 0.2, -0.5], [0.0, -0.1, 0.1]])
    c, z = center_depth_loss(site_pred, site_gt)
    assert math.isclose(float(c), (0.3 + 0.1) / 2, rel_tol=1e-6) and math.isclose(float(z), 0.3, rel_tol=1e-6)
    R_pred, R_gt = _random_rotations(2, gen).float(), _random_rotations(2, gen).float()
    pts, ext = torch.rand(2, 20, 3), torch.ones(2, 3)
    loss = PoseLoss(w_rot=2.0, w_center=0.5, w_z=3.0)
    total, terms = loss(R_pred, R_gt, site_pred, site_gt, pts, ext)
    assert set(terms) == {"rot", "center", "z"}
    assert torch.isclose(total, 2.0 * terms["rot"] + 0.5 * terms["center"] + 3.0 * terms["z"])
    assert torch.isclose(terms["rot"], point_matching_loss(R_pred, R_gt, pts, extents=ext))
    assert "w_rot=2.0" in repr(loss)


def test_closest_by_rotation(gen):
    B = 3
    sym_R, _ = pad_symmetries([symmetry_transforms(CYLINDER, 0.1, dtype=D)] * B)
    pts = torch.randn(B, 40, 3, generator=gen, dtype=D) * 0.05
    R_pred, R_gt = _random_rotations(B, gen), _random_rotations(B, gen)
    loss = point_matching_loss(R_pred, R_gt, pts, sym_R, closest="rotation")
    # Reference: the symmetric ground truth with the smallest geodesic angle, then the plain loss.
    angles = torch.stack(
        [
            torch.stack([torch.arccos(((R_pred[b].T @ R_gt[b] @ S).trace() - 1).clamp(-2, 2) / 2) for S in sym_R[b]])
            for b in range(B)
        ]
    )
    best = angles.argmin(1)
    R_ref = torch.stack([R_gt[b] @ sym_R[b, best[b]] for b in range(B)])
    assert torch.isclose(loss, point_matching_loss(R_pred, R_ref, pts))
    # Still invariant under equivalent ground truths, and never below the loss-optimal choice.
    assert torch.isclose(point_matching_loss(R_pred, R_gt @ sym_R[:, 17], pts, sym_R, closest="rotation"), loss)
    assert loss >= point_matching_loss(R_pred, R_gt, pts, sym_R) - 1e-12
    with pytest.raises(ValueError, match="closest"):
        point_matching_loss(R_pred, R_gt, pts, sym_R, closest="angle")
    assert "closest='rotation'" in repr(PoseLoss(closest="rotation"))


def test_relative_depth_loss_is_the_relative_error_of_the_decoded_depth(gen):
    K = torch.tensor([[[300.0, 0.0, 150.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]]]).expand(4, 3, 3)
    t = torch.tensor([[0.0, 0.0, 0.5], [0.05, -0.02, 0.7], [-0.03, 0.04, 0.4], [0.0, 0.01, 0.9]])
    t_pred = t * torch.tensor([1.0, 1.0, 1.2]) + torch.tensor([0.01, 0.0, -0.03])
    center, side = torch.tensor([[150.0, 120.0]]).expand(4, 2), torch.tensor([60.0, 90.0, 120.0, 150.0])
    site_gt, site_pred = (site_encode(x, K, center, side, 32) for x in (t, t_pred))
    _, z = center_depth_loss(site_pred, site_gt, "relative")
    expected = ((site_decode(site_pred, K, center, side, 32)[:, 2] - t[:, 2]).abs() / t[:, 2]).mean()
    assert torch.isclose(z, expected, rtol=1e-5)
    _, z_abs = center_depth_loss(site_pred, site_gt)
    assert not torch.isclose(z, z_abs)  # the ROIs' zoom ratios differ: the two forms weigh them differently
    # the same δz error weighs more where δz (small box, large zoom ratio) is smaller
    grad = torch.zeros_like(site_gt, requires_grad=True)
    center_depth_loss(site_gt + 0.1 + grad, site_gt, "relative")[1].backward()
    order = site_gt[:, 2].argsort()
    assert bool((grad.grad[order, 2].diff() < 0).all())
    loss = PoseLoss(depth="relative")
    _, terms = loss(
        torch.eye(3)[None].expand(4, 3, 3),
        torch.eye(3)[None].expand(4, 3, 3),
        site_pred,
        site_gt,
        torch.rand(4, 9, 3),
        torch.ones(4, 3),
    )
    assert torch.isclose(terms["z"], expected, rtol=1e-5) and "depth='relative'" in repr(loss)
    with pytest.raises(ValueError, match="loss.pose.depth"):
        PoseLoss(depth="log")
    with pytest.raises(ValueError, match="δz > 0"):
        center_depth_loss(site_pred, site_gt * torch.tensor([1.0, 1.0, -1.0]), "relative")
