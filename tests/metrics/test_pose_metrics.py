"""ADD / ADD-S / ADD(-S), recall, rotation/translation errors, 5°5cm, projection error: hand cases and references."""

import math

import pytest
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from pppkit.metrics import (
    add,
    add_or_adds,
    add_s,
    adds_recall,
    projection_error,
    rotation_error,
    translation_error,
    within_deg_cm,
)

D = torch.float64
A = 0.05
CUBE = torch.tensor([[sx, sy, sz] for sx in (-A, A) for sy in (-A, A) for sz in (-A, A)], dtype=D)[None]
RZ90 = torch.tensor([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]], dtype=D)
I = torch.eye(3, dtype=D)[None]
T = torch.tensor([[0.0, 0.0, 0.6]], dtype=D)


def _cylinder(n_angle=72, n_height=5, r=0.03, h=0.1):
    a = torch.arange(n_angle, dtype=D) * 2 * math.pi / n_angle
    z = torch.linspace(-h / 2, h / 2, n_height, dtype=D)
    aa, zz = torch.meshgrid(a, z, indexing="ij")
    return torch.stack([r * aa.cos(), r * aa.sin(), zz], -1).reshape(1, -1, 3)


def _rz(theta):
    c, s = math.cos(theta), math.sin(theta)
    return torch.tensor([[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]], dtype=D)


def test_add_cube_hand_cases():
    # 90° about z moves every corner by 2a; a pure shift moves every point by |d|.
    assert torch.isclose(add(RZ90, T, I, T, CUBE), torch.tensor([2 * A], dtype=D))
    d = torch.tensor([[0.003, -0.004, 0.0]], dtype=D)
    assert torch.isclose(add(I, T + d, I, T, CUBE), torch.tensor([0.005], dtype=D))
    # The cube's corner set is invariant under 90° about z: ADD-S is 0.
    assert add_s(RZ90, T, I, T, CUBE) == 0


def test_cylinder_add_s_small_add_large():
    pts = _cylinder()
    step = 2 * math.pi / 72
    for theta, bound in ((5 * step, 1e-12), (0.5 * step, 0.03 * 2 * math.sin(step / 4) + 1e-12)):
        R = _rz(theta)
        e_adds = float(add_s(R, T, I, T, pts))
        e_add = float(add(R, T, I, T, pts))
        assert e_adds <= bound
        assert math.isclose(e_add, 0.03 * 2 * math.sin(theta / 2), rel_tol=1e-9)


def test_add_s_paths_match_kdtree_reference():
    g = torch.Generator().manual_seed(0)
    pts = torch.randn(3, 700, 3, generator=g, dtype=D) * 0.05
    R_pred = torch.from_numpy(Rotation.random(3, random_state=1).as_matrix())
    R_gt = torch.from_numpy(Rotation.random(3, random_state=2).as_matrix())
    t_pred, t_gt = torch.randn(3, 3, generator=g, dtype=D) * 0.01 + 0.5, torch.full((3, 3), 0.5, dtype=D)
    ref = []
    for b in range(3):
        est = pts[b].numpy() @ R_pred[b].numpy().T + t_pred[b].numpy()
        gt = pts[b].numpy() @ R_gt[b].numpy().T + t_gt[b].numpy()
        ref.append(cKDTree(est).query(gt)[0].mean())
    ref = torch.tensor(ref, dtype=D)
    torch_full = add_s(R_pred, t_pred, R_gt, t_gt, pts, method="torch")
    torch_chunked = add_s(R_pred, t_pred, R_gt, t_gt, pts, method="torch", chunk_elements=5000)
    kd = add_s(R_pred, t_pred, R_gt, t_gt, pts, method="kdtree")
    for out in (torch_full, torch_chunked, kd):
        assert torch.allclose(out, ref, rtol=1e-12, atol=1e-15)
    assert torch.equal(torch_full, torch_chunked)


def test_add_s_float32_accuracy_near_zero():
    # cdist's matrix-product form alone would give ~1e-4 m here; the exact recomputation gives ~1e-8.
    pts = (torch.rand(1, 500, 3) * 0.1).float()
    t = torch.tensor([[0.3, -0.2, 1.5]])
    e = add_s(torch.eye(3)[None], t, torch.eye(3)[None], t, pts, method="torch")
    assert float(e) < 1e-6


def test_add_s_differentiable_and_nan_safe():
    R = I.clone().requires_grad_()
    t = (T + 0.01).requires_grad_()
    add_s(R, t, I, T, CUBE).backward()
    assert torch.isfinite(t.grad).all() and torch.isfinite(R.grad).all()
    nan_R = torch.full_like(I, math.nan)
    assert torch.isnan(add_s(nan_R, T, I, T, CUBE, method="kdtree")).all()
    assert torch.isnan(add(nan_R, T, I, T, CUBE)).all()
    with pytest.raises(ValueError, match="method"):
        add_s(I, T, I, T, CUBE, method="brute")


def test_add_or_adds_picks_per_sample():
    R = RZ90.expand(2, 3, 3)
    out = add_or_adds(
        R, T.expand(2, 3), I.expand(2, 3, 3), T.expand(2, 3), CUBE.expand(2, 8, 3), torch.tensor([True, False])
    )
    assert out[0] == 0 and torch.isclose(out[1], torch.tensor(2 * A, dtype=D))


def test_adds_recall_failures_are_misses():
    err = torch.tensor([0.1, 0.2499, 0.25, 0.5, 0.1, math.nan])
    diam = torch.full((6,), 0.5)
    success = torch.tensor([True, True, True, True, False, True])
    # Threshold 0.5·0.5 = 0.25 (exact): hits 0.1, 0.2499; 0.25 is not below; the failure and NaN are misses.
    assert adds_recall(err, diam, 0.5, success) == pytest.approx(2 / 6)
    assert adds_recall(err, diam, 0.5) == pytest.approx(3 / 6)
    assert math.isnan(adds_recall(torch.zeros(0), torch.zeros(0)))
    with pytest.raises(ValueError, match="diameters"):
        adds_recall(err, diam[:3])


def test_rotation_error_matches_scipy_and_is_safe():
    Rs = Rotation.random(20, random_state=3)
    Rp = torch.from_numpy(Rs.as_matrix())
    ref = Rs.magnitude() * 180 / math.pi
    assert torch.allclose(rotation_error(Rp, I.expand(20, 3, 3)), torch.from_numpy(ref), atol=1e-9)
    # At 0° and 180° (acos'(±1) = ∞) values are exact and gradients finite.
    for R in (I, _rz(math.pi)):
        Rg = R.clone().requires_grad_()
        e = rotation_error(Rg, I)
        e.sum().backward()
        assert torch.isfinite(Rg.grad).all()
    assert rotation_error(I, I) == 0 and torch.isclose(rotation_error(_rz(math.pi), I), torch.tensor([180.0], dtype=D))
    # Symmetry-aware: 90° about z is 0° for a 4-fold symmetric object.
    sym = torch.cat([I, RZ90, RZ90 @ RZ90, RZ90.transpose(1, 2)])[None]
    assert rotation_error(RZ90, I, sym_R=sym) < 1e-6


def test_translation_error_and_5deg5cm():
    assert torch.isclose(
        translation_error(T + torch.tensor([[0.03, 0.04, 0.0]], dtype=D), T), torch.tensor([0.05], dtype=D)
    )
    Rp = torch.cat([_rz(math.radians(4.9)), _rz(math.radians(5.1)), I, torch.full_like(I, math.nan)])
    tp = torch.cat([T, T, T + torch.tensor([[0.0, 0.0, 0.051]], dtype=D), T])
    ok = within_deg_cm(Rp, tp, I.expand(4, 3, 3), T.expand(4, 3))
    assert ok.tolist() == [True, False, False, False]


def test_projection_error_hand_case():
    K = torch.tensor([[[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]]], dtype=D)
    pts = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]]], dtype=D)
    t = torch.tensor([[0.0, 0.0, 1.0]], dtype=D)
    dx = torch.tensor([[0.01, 0.0, 0.0]], dtype=D)
    # Shift 1 cm in x: 600·0.01/1 px at z = 1, 600·0.01/1.1 px at z = 1.1.
    e = projection_error(I, t + dx, I, t, pts, K)
    assert torch.isclose(e, torch.tensor([(6.0 + 6.0 / 1.1) / 2], dtype=D))
    behind = projection_error(I, -t, I, t, pts, K)
    assert torch.isinf(behind).all()
