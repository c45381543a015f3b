import cv2
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from pppkit.geometry import sample_box_views
from pppkit.pnp import PoseResult, dense_ransac_pnp, ransac_pnp

D = torch.float64


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"method": "iterative"},
        {"method": "sqpnp"},
        {"refine_lm": False},
        {"usac": "magsac"},
        {"usac": "accurate", "method": "sqpnp"},
    ],
)
def test_ransac_accuracy_with_30_percent_outliers(kwargs, correspondences, rot_err):
    X, x, K, R, t, bad = correspondences(24, noise_px=0.5, outliers=0.3)
    assert 0.25 < bad.double().mean() < 0.35
    res = ransac_pnp(X, x, K, **kwargs)
    assert isinstance(res, PoseResult) and res.success.all()
    assert rot_err(res.R, R).median() < 0.5
    assert ((res.t - t).norm(dim=1) / t[:, 2]).median() < 0.01
    # the inliers found are about the true inliers (threshold 2 px vs 0.5 px noise)
    assert ((res.inliers - (~bad).sum(1)).abs() <= 0.05 * X.shape[1]).all()
    assert (res.residual < 1.0).all() and (res.time_ms > 0).all()


def test_ransac_matches_direct_opencv_call(correspondences):
    X, x, K, _, _, _ = correspondences(3, outliers=0.2, seed=3)
    res = ransac_pnp(X, x, K, refine_lm=False, method="iterative", seed=5)
    for b in range(3):
        cv2.setRNGSeed(5)
        ok, rvec, tvec, _ = cv2.solvePnPRansac(
            X[b].numpy(),
            x[b].numpy(),
            K[b].numpy(),
            None,
            iterationsCount=200,
            reprojectionError=2.0,
            confidence=0.99,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
        assert ok
        assert np.allclose(res.R[b].numpy(), cv2.Rodrigues(rvec)[0], atol=1e-9)
        assert np.allclose(res.t[b].numpy(), tvec.ravel(), atol=1e-9)


def test_ransac_valid_mask_excludes_points(correspondences, rot_err):
    X, x, K, R, t, bad = correspondences(4, outliers=0.45, noise_px=0.0, seed=4)
    res = ransac_pnp(X, x, K, ~bad, refine_lm=False, iterations=5)  # only inliers: any sample is right
    assert res.success.all() and rot_err(res.R, R).max() < 1e-4  # acos resolution
    assert torch.equal(res.inliers, (~bad).sum(1))


def test_ransac_failures_are_flagged_not_raised(correspondences):
    X, x, K, _, _, _ = correspondences(5, outliers=0.0, seed=5)
    valid = torch.ones(5, X.shape[1], dtype=torch.bool)
    valid[1, 3:] = False  # 3 points
    valid[2] = False  # no points
    X = X.clone()
    X[3] = 0.0  # all model points identical: OpenCV cannot solve
    x = x.clone()
    x[4] = float("nan")  # garbage input
    res = ransac_pnp(X, x, K, valid)
    assert res.success.tolist() == [True, False, False, False, False]
    assert torch.isfinite(res.R[0]).all()
    assert res.R[1:].isnan().all() and res.t[1:].isnan().all() and res.residual[1:].isnan().all()
    assert (res.inliers[1:] == 0).all()


def test_ransac_exactly_four_points_and_keeps_dtype(correspondences, rot_err):
    X, x, K, R, _, _ = correspondences(2, points=4, noise_px=0.0, outliers=0.0, seed=6)
    res = ransac_pnp(X.float(), x.float(), K.float(), refine_lm=False)
    assert res.R.dtype == torch.float32 and res.success.dtype == torch.bool and res.inliers.dtype == torch.int64
    # P3P on 4 points has a unique answer here, or OpenCV gives up: either way no exception and no identity
    ok = res.success
    assert (rot_err(res.R[ok].double(), R[ok]) < 0.1).all()
    assert res.R[~ok].isnan().all()


def test_ransac_argument_errors(correspondences):
    X, x, K, _, _, _ = correspondences(1)
    with pytest.raises(ValueError, match="method"):
        ransac_pnp(X, x, K, method="dls")
    with pytest.raises(ValueError, match="usac"):
        ransac_pnp(X, x, K, usac="lmeds")
    with pytest.raises(ValueError, match="points_2d"):
        ransac_pnp(X, x[:, :-1], K)
    with pytest.raises(TypeError, match="valid"):
        ransac_pnp(X, x, K, torch.ones(1, X.shape[1]))


def box_scene(n: int, seed: int, out_size: int = 64):
    K = torch.tensor([[351.45, 0.0, 303.65], [0.0, 351.48, 251.42], [0.0, 0.0, 1.0]], dtype=D)
    v = sample_box_views(
        n,
        out_size,
        torch.tensor([0.18, 0.12, 0.07], dtype=D),
        K,
        (512, 612),
        depth=(0.4, 1.2),
        lateral=0.25,
        zoom_in=False,
        generator=torch.Generator().manual_seed(seed),
    )
    return v.nocs, v.mask, v.extents, v.K, v.roi_center, v.roi_size, v.R, v.t


def test_dense_ransac_on_analytic_box_nocs(rot_err):
    nocs, mask, extents, K, roi_center, roi_size, R, t = box_scene(10, seed=7)
    assert mask.sum((1, 2, 3)).min() > 300
    res = dense_ransac_pnp(nocs, mask, extents, K, roi_center, roi_size)
    assert res.success.all()
    assert rot_err(res.R, R).max() < 0.1
    assert (res.t - t).norm(dim=1).max() < 1e-3
    assert res.residual.max() < 0.05
    # float32 maps and soft masks (probabilities) work too; the threshold selects pixels
    res32 = dense_ransac_pnp(
        nocs.float(), 0.9 * mask.float(), extents.float(), K.float(), roi_center.float(), roi_size.float()
    )
    assert res32.success.all() and rot_err(res32.R.double(), R).max() < 0.1
    empty = dense_ransac_pnp(nocs, 0.9 * mask, extents, K, roi_center, roi_size, mask_threshold=0.95)
    assert not empty.success.any()


def test_dense_ransac_noisy_nocs_is_robust(rot_err):
    nocs, mask, extents, K, roi_center, roi_size, R, _ = box_scene(6, seed=8)
    g = torch.Generator().manual_seed(0)
    noisy = (nocs + 0.003 * torch.randn(nocs.shape, generator=g, dtype=D)) * mask
    wrong = (torch.rand(mask.shape, generator=g, dtype=D) < 0.2) & mask.bool()
    noisy = torch.where(wrong, torch.rand(nocs.shape, generator=g, dtype=D), noisy)
    res = dense_ransac_pnp(noisy, mask, extents, K, roi_center, roi_size, reproj_threshold=3.0)
    assert res.success.all() and rot_err(res.R, R).median() < 2.0


def test_dense_ransac_takes_cells_by_predicted_coverage():
    nocs, mask, extents, K, roi_center, roi_size, R, _ = box_scene(2, seed=3)
    cover = 0.3 * mask  # a head trained on coverage targets: every object cell predicted 30 % covered
    assert dense_ransac_pnp(nocs, cover, extents, K, roi_center, roi_size, mask_threshold=0.25).success.all()
    assert not dense_ransac_pnp(nocs, cover, extents, K, roi_center, roi_size, mask_threshold=0.5).success.any()
    with pytest.raises(ValueError, match="mask_threshold"):
        dense_ransac_pnp(nocs, cover, extents, K, roi_center, roi_size, mask_threshold=1.0)


@pytest.mark.parametrize("overrides", [[], ["pnp.ransac.usac=magsac", "pnp.ransac.method=sqpnp"]])
def test_dense_ransac_runs_on_the_configured_settings(overrides, rot_err):
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        settings = OmegaConf.to_container(compose("eval", ["ckpt=unused", *overrides]).pnp.ransac)
    assert settings["usac"] == (None if not overrides else "magsac")
    nocs, mask, extents, K, roi_center, roi_size, R, _ = box_scene(3, seed=9)
    res = dense_ransac_pnp(nocs, mask, extents, K, roi_center, roi_size, **settings)
    assert res.success.all() and rot_err(res.R, R).max() < 0.1
    with pytest.raises(ValueError, match="usac"):
        dense_ransac_pnp(nocs, mask, extents, K, roi_center, roi_size, **{**settings, "usac": "lmeds"})
