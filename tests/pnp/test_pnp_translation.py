import numpy as np
import pytest
import torch
from scipy.optimize import least_squares

from pppkit.geometry import egocentric_to_allocentric, render_box_nocs
from pppkit.pnp import dense_correspondences, dense_fit_translation, dense_ransac_pnp, fit_translation

D = torch.float64


def test_noise_free_translation_is_exact_from_the_linear_solution_on(correspondences):
    X, x, K, R, t, _ = correspondences(6, points=30, noise_px=0.0, outliers=0.0)
    for steps in (0, 4):
        assert torch.allclose(fit_translation(R, X, x, K, steps=steps), t, atol=1e-9)


def _scipy_translation(X, x, K, R, t0, w, loss="linear", f_scale=1.0):
    """Reference: scipy's least squares of the weighted pixel residuals over t alone."""
    sw = np.sqrt(w)

    def residuals(t):
        p = (X @ R.T + t) @ K.T
        return ((p[:, :2] / p[:, 2:] - x) * sw[:, None]).ravel()

    return least_squares(residuals, t0, loss=loss, f_scale=f_scale, xtol=1e-14, ftol=1e-14, gtol=1e-14).x


def test_weighted_least_squares_matches_scipy(correspondences):
    X, x, K, R, t, _ = correspondences(5, points=40, noise_px=2.0, outliers=0.0, seed=3)
    w = torch.rand(5, 40, generator=torch.Generator().manual_seed(1), dtype=D) + 0.1
    fitted = fit_translation(R, X, x, K, w, steps=6)
    linear = fit_translation(R, X, x, K, w, steps=0)
    for b in range(5):
        ref = _scipy_translation(X[b].numpy(), x[b].numpy(), K[b].numpy(), R[b].numpy(), t[b].numpy(), w[b].numpy())
        assert np.allclose(fitted[b].numpy(), ref, atol=1e-9)
    # the Gauss-Newton steps matter: the linear (algebraic) solution is not the pixel-error minimum
    assert (linear - fitted).abs().max() > 1e-6


def test_huber_rejects_outliers_that_plain_least_squares_follows(correspondences):
    X, x, K, R, t, bad = correspondences(6, points=120, noise_px=0.5, outliers=0.3, seed=4)
    plain = fit_translation(R, X, x, K)
    robust = fit_translation(R, X, x, K, steps=10, robust_px=1.0)
    assert (robust - t).norm(dim=1).max() < 0.25 * (plain - t).norm(dim=1).min()
    # the outliers still pull linearly under Huber: compare with the outlier-free fit
    keep = ~bad[0]
    alone = fit_translation(R[:1], X[:1, keep], x[:1, keep], K[:1], steps=6)
    assert (robust[0] - alone[0]).norm() < 0.05 * (plain[0] - alone[0]).norm()


def test_zero_weights_remove_points_and_too_few_points_fail(correspondences):
    X, x, K, R, t, bad = correspondences(3, points=50, noise_px=0.3, outliers=0.3, seed=5)
    weighted = fit_translation(R, X, x, K, (~bad).to(D))
    for b in range(3):
        keep = ~bad[b]
        alone = fit_translation(R[b : b + 1], X[b : b + 1, keep], x[b : b + 1, keep], K[b : b + 1])
        assert torch.allclose(weighted[b], alone[0], atol=1e-10)
    w = torch.zeros(3, 50, dtype=D)
    w[0, :2], w[1, :1] = 1.0, 1.0  # two points suffice; one does not; none does not
    out = fit_translation(R, X, x, K, w)
    assert torch.isfinite(out[0]).all() and out[1:].isnan().all()


def test_input_errors_name_the_argument(correspondences):
    X, x, K, R, _, _ = correspondences(2, points=10)
    with pytest.raises(ValueError, match="weights must be non-negative"):
        fit_translation(R, X, x, K, -torch.ones(2, 10, dtype=D))
    with pytest.raises(ValueError, match="robust_px"):
        fit_translation(R, X, x, K, robust_px=0.0)
    with pytest.raises(ValueError, match="points_2d"):
        fit_translation(R, X, x[:, :5], K)


def test_fit_translation_gradcheck(correspondences):
    X, x, K, R, _, _ = correspondences(2, points=8, noise_px=0.5, outliers=0.0, seed=6)
    w = torch.rand(2, 8, generator=torch.Generator().manual_seed(0), dtype=D) + 0.5
    inputs = (X.clone().requires_grad_(True), x.clone().requires_grad_(True), w.requires_grad_(True))
    assert torch.autograd.gradcheck(
        lambda pts, px, ww: fit_translation(R, pts, px, K, ww, steps=2, robust_px=1.0),
        inputs,
        atol=1e-6,
        rtol=1e-4,
        fast_mode=True,
    )


def _box_scene():
    K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=D)
    R = torch.tensor([[[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0], [0.48, 0.64, 0.6]]], dtype=D)
    t = torch.tensor([[0.15, -0.1, 0.8]], dtype=D)
    extents = torch.tensor([[0.2, 0.15, 0.1]], dtype=D)
    center, size = torch.tensor([[410.0, 180.0]], dtype=D), torch.tensor([220.0], dtype=D)
    nocs, mask = render_box_nocs(R, t, extents, K, center, size, 64)
    return K, R, t, extents, center, size, nocs, mask


def test_hybrid_recovers_the_pose_from_the_allocentric_rotation_and_a_far_start():
    K, R, t, extents, center, size, nocs, mask = _box_scene()
    R_allo = egocentric_to_allocentric(R, t)
    # off-axis object: the egocentric rotation of the wrong start differs from R by degrees, so a
    # single round (rotation taken from t_init) leaves an error the later rounds remove (about 15x each)
    start = t * torch.tensor([[0.7, 1.3, 1.2]], dtype=D)
    res = dense_fit_translation(R_allo, start, nocs, mask, extents, K, center, size, rounds=6)
    one = dense_fit_translation(R_allo, start, nocs, mask, extents, K, center, size, rounds=1)
    assert res.success.all() and torch.allclose(res.t, t, atol=1e-6) and torch.allclose(res.R, R, atol=1e-6)
    assert (one.t - t).norm() > 1e-4
    assert int(res.inliers[0]) == int((mask > 0.5).sum()) and float(res.residual[0]) < 1e-3


def test_hybrid_uses_the_cells_ransac_uses_and_fails_without_cells():
    K, R, t, extents, center, size, nocs, mask = _box_scene()
    X, x = dense_correspondences(nocs, extents, center, size)
    ransac = dense_ransac_pnp(nocs, mask, extents, K, center, size)
    hybrid = dense_fit_translation(egocentric_to_allocentric(R, t), t, nocs, mask, extents, K, center, size)
    assert int(ransac.inliers[0]) == int(hybrid.inliers[0]) == int((mask > 0.5).sum())
    assert X.shape == (1, 64 * 64, 3) and x.shape == (1, 64 * 64, 2)
    empty = dense_fit_translation(
        egocentric_to_allocentric(R, t), t, nocs, torch.zeros_like(mask), extents, K, center, size
    )
    assert not empty.success.any() and empty.t.isnan().all() and int(empty.inliers[0]) == 0
    with pytest.raises(ValueError, match="mask_threshold"):
        dense_fit_translation(
            egocentric_to_allocentric(R, t), t, nocs, mask, extents, K, center, size, mask_threshold=1.0
        )
