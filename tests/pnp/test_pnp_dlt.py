import cv2
import numpy as np
import pytest
import torch

from pppkit.pnp import dlt_pnp, gauss_newton_refine, reprojection_errors

D = torch.float64


def test_dlt_noise_free_is_exact(correspondences, rot_err):
    X, x, K, R, t, _ = correspondences(8, points=50, noise_px=0.0, outliers=0.0)
    for steps in (0, 3):
        res = dlt_pnp(X, x, K, refine_steps=steps)
        assert res.success.all()
        assert torch.allclose(res.R, R, atol=1e-8) and torch.allclose(res.t, t, atol=1e-8)
        assert (res.residual < 1e-6).all() and (res.inliers == 50).all()


def test_gauss_newton_matches_opencv_iterative_and_lowers_residual(correspondences, rot_err):
    X, x, K, R, t, _ = correspondences(8, points=60, noise_px=2.0, outliers=0.0, seed=1)
    dlt = dlt_pnp(X, x, K)
    gn = dlt_pnp(X, x, K, refine_steps=5)
    assert (gn.residual < dlt.residual + 1e-9).all() and gn.residual.mean() < dlt.residual.mean()
    for b in range(8):
        ok, rvec, tvec = cv2.solvePnP(X[b].numpy(), x[b].numpy(), K[b].numpy(), None, flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        # the same least-squares minimum as OpenCV's Levenberg-Marquardt
        assert np.allclose(gn.R[b].numpy(), cv2.Rodrigues(rvec)[0], atol=1e-6)
        assert np.allclose(gn.t[b].numpy(), tvec.ravel(), atol=1e-6)


def test_zero_weights_remove_points(correspondences):
    X, x, K, _, _, bad = correspondences(4, points=80, noise_px=0.3, outliers=0.3, seed=2)
    w = (~bad).to(D)
    weighted = dlt_pnp(X, x, K, w, refine_steps=3)
    for b in range(4):
        keep = ~bad[b]
        alone = dlt_pnp(X[b : b + 1, keep], x[b : b + 1, keep], K[b : b + 1], refine_steps=3)
        assert torch.allclose(weighted.R[b], alone.R[0], atol=1e-9) and torch.allclose(
            weighted.t[b], alone.t[0], atol=1e-9
        )
    assert torch.equal(weighted.inliers, (~bad).sum(1))
    unweighted = dlt_pnp(X, x, K, refine_steps=3)
    assert (unweighted.t - weighted.t).norm(dim=1).min() > 1e-3  # outliers do hurt the non-robust solver


def test_batched_equals_per_element(correspondences):
    X, x, K, _, _, _ = correspondences(5, points=30, noise_px=1.0, outliers=0.0, seed=3)
    batched = dlt_pnp(X, x, K, refine_steps=2)
    for b in range(5):
        one = dlt_pnp(X[b : b + 1], x[b : b + 1], K[b : b + 1], refine_steps=2)
        assert torch.allclose(batched.R[b], one.R[0], atol=1e-10)


def test_dlt_failures_are_flagged(correspondences):
    X, x, K, _, _, _ = correspondences(4, points=20, noise_px=0.0, outliers=0.0, seed=4)
    w = torch.ones(4, 20, dtype=D)
    w[1, 5:] = 0.0  # five points only
    X = X.clone()
    X[2, :, 2] = 0.0  # planar: kornia's DLT rejects it
    res = dlt_pnp(X, x, K, w, refine_steps=2)
    assert res.success.tolist() == [True, False, False, True]
    assert res.R[1:3].isnan().all() and res.t[1:3].isnan().all() and (res.inliers[1:3] == 0).all()
    few = dlt_pnp(X[:, :5], x[:, :5], K)
    assert not few.success.any() and few.R.isnan().all()
    with pytest.raises(ValueError, match="non-negative"):
        dlt_pnp(X, x, K, -w)
    with pytest.raises(ValueError, match="weights"):
        dlt_pnp(X, x, K, w[:, :-1])


def test_dlt_gauss_newton_gradcheck(correspondences):
    X, x, K, _, _, _ = correspondences(2, points=8, noise_px=0.5, outliers=0.0, seed=5)
    w = torch.rand(2, 8, generator=torch.Generator().manual_seed(0), dtype=D) + 0.5

    def solve(points_2d, weights):
        res = dlt_pnp(X, points_2d, K, weights, refine_steps=2)
        return res.R, res.t

    inputs = (x.clone().requires_grad_(True), w.requires_grad_(True))
    assert torch.autograd.gradcheck(solve, inputs, atol=1e-6, rtol=1e-4, fast_mode=True)


def test_gauss_newton_refine_gradcheck_and_convergence(correspondences, rot_err):
    X, x, K, R, t, _ = correspondences(2, points=10, noise_px=0.0, outliers=0.0, seed=6)
    R0 = R @ torch.linalg.matrix_exp(
        torch.tensor([[0.0, -0.02, 0.01], [0.02, 0.0, -0.03], [-0.01, 0.03, 0.0]], dtype=D)
    )
    R1, t1 = gauss_newton_refine(R0, t + 0.01, X, x, K, steps=6)
    assert rot_err(R1, R).max() < 1e-5 and (t1 - t).abs().max() < 1e-9
    assert reprojection_errors(R1, t1, X, x, K).max() < 1e-6
    inputs = (R0.clone().requires_grad_(True), (t + 0.01).requires_grad_(True), X.clone().requires_grad_(True))
    assert torch.autograd.gradcheck(
        lambda r, tt, pts: gauss_newton_refine(r, tt, pts, x, K, steps=2), inputs, fast_mode=True
    )


def test_gauss_newton_keeps_the_pose_of_an_element_it_cannot_solve_and_solves_the_others(correspondences):
    X, x, K, R, t, _ = correspondences(2, points=10, noise_px=0.0, outliers=0.0, seed=7)
    X, x, K, R, t = (v.float() for v in (X, x, K, R, t))
    X = X.clone()
    X[1, 3] = float("nan")  # a broken correspondence: element 1's normal equations have no finite solution
    R0 = R @ torch.linalg.matrix_exp(torch.tensor([[0.0, -0.02, 0.0], [0.02, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    t0 = t + 0.01
    R1, t1 = gauss_newton_refine(R0, t0, X, x, K, torch.ones(2, 10), steps=4)
    assert torch.allclose(R1[0], R[0], atol=1e-4) and torch.allclose(t1[0], t[0], atol=1e-4)
    assert torch.equal(R1[1], R0[1]) and torch.equal(t1[1], t0[1])
