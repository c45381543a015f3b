"""Translation from 2D–3D correspondences with the rotation held fixed, and the learned-rotation hybrid solver.

With the rotation known, the translation is a 3-parameter least-squares problem: a learned head's
rotation can be combined with the translation the dense NOCS give. What that gives on the thin
metals, where Patch-PnP's depth is its largest error: docs/results.md.
"""

from __future__ import annotations

import time

import torch
from torch import Tensor

from pppkit._checks import check_batch, check_floating, check_shape
from pppkit.geometry import allocentric_to_egocentric
from pppkit.geometry.camera import inverse_3x3
from pppkit.geometry.points import project_points
from pppkit.pnp.dense import coverage_weights, dense_correspondences
from pppkit.pnp.dlt import pixel_jacobian, reprojection_errors
from pppkit.pnp.result import PoseResult

__all__ = ["fit_translation", "dense_fit_translation"]

_MIN_POINTS = 2  # two points fix the three unknowns (four equations)


def _solve3(H: Tensor, g: Tensor, ok: Tensor) -> tuple[Tensor, Tensor]:
    """``H⁻¹ g`` for (B, 3, 3) systems and which rows solved: rows not ``ok`` get the identity, and
    ``solve_ex`` reports a singular row instead of raising, so one bad ROI never fails the batch."""
    eye = torch.eye(3, dtype=H.dtype, device=H.device).expand_as(H)
    x, info = torch.linalg.solve_ex(torch.where(ok[:, None, None], H, eye), g[..., None])
    x = x[..., 0]
    return x, ok & (info == 0) & torch.isfinite(x).all(1)


def fit_translation(
    R: Tensor,
    points_3d: Tensor,
    points_2d: Tensor,
    K: Tensor,
    weights: Tensor | None = None,
    *,
    steps: int = 5,
    robust_px: float | None = None,
) -> Tensor:
    r"""The translation that best reprojects model points with the rotation ``R`` held fixed (batched, differentiable).

    Minimises :math:`\sum_i w_i\,\rho(\|\pi(K(R X_i + t)) - x_i\|)` over :math:`t` only, with
    :math:`\rho(e) = e^2` (``robust_px=None``) or Huber's loss of threshold ``robust_px`` pixels.
    First the linear solution: with :math:`(a_i, b_i)` the normalised coordinates
    :math:`K^{-1} x_i` and :math:`Y_i = R X_i`, each point gives
    :math:`t_x - a_i t_z = a_i Y_{i,z} - Y_{i,x}` and :math:`t_y - b_i t_z = b_i Y_{i,z} - Y_{i,y}`,
    solved in weighted least squares; then ``steps`` Gauss–Newton steps on the pixel error (each step
    an iteratively reweighted one when ``robust_px`` is set). Weights multiply each point's squared
    error; a zero weight removes the point.

    Args:
        R: object-to-camera rotations of shape :math:`(B, 3, 3)`.
        points_3d: model points of shape :math:`(B, N, 3)` (metres).
        points_2d: their pixels of shape :math:`(B, N, 2)`.
        K: intrinsics of shape :math:`(B, 3, 3)`, upper triangular.
        weights: non-negative weights of shape :math:`(B, N)`; ones when ``None``.
        steps: Gauss–Newton steps after the linear solution (0: the linear solution).
        robust_px: Huber threshold in pixels; ``None`` for plain least squares.

    Returns:
        Translations of shape :math:`(B, 3)` (metres); NaN where fewer than 2 points have a positive
        weight, the system is singular or the solution is behind the camera.

    Example:
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
        >>> X = torch.rand(1, 20, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 0.5
        >>> t = torch.tensor([[0.1, -0.05, 2.0]], dtype=torch.float64)
        >>> x = (X + t[:, None]) @ K[0].T
        >>> torch.allclose(fit_translation(torch.eye(3, dtype=torch.float64)[None], X, x[..., :2] / x[..., 2:], K), t)
        True
    """
    check_shape(R, "R", ("B", 3, 3))
    check_floating(check_shape(points_3d, "points_3d", ("B", "N", 3)), "points_3d")
    check_shape(points_2d, "points_2d", (points_3d.shape[0], points_3d.shape[1], 2))
    check_shape(K, "K", ("B", 3, 3))
    check_batch({"R": R, "points_3d": points_3d, "K": K})
    if weights is None:
        weights = torch.ones_like(points_3d[..., 0])
    else:
        check_shape(weights, "weights", tuple(points_3d.shape[:2]))
        if bool((weights < 0).any()):
            raise ValueError("weights must be non-negative")
        weights = weights.to(points_3d)
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    if robust_px is not None and not robust_px > 0:
        raise ValueError(f"robust_px must be > 0 pixels or None, got {robust_px}")
    R = R.to(points_3d)
    K = K.to(points_3d)
    Y = points_3d @ R.transpose(1, 2)
    homogeneous = torch.cat((points_2d.to(points_3d), torch.ones_like(points_2d[..., :1])), dim=-1)
    ray = homogeneous @ inverse_3x3(K).transpose(1, 2)
    a, b = ray[..., 0] / ray[..., 2], ray[..., 1] / ray[..., 2]
    c1, c2 = a * Y[..., 2] - Y[..., 0], b * Y[..., 2] - Y[..., 1]
    # Σ w A_i^T A_i and Σ w A_i^T c_i for A_i = [[1, 0, -a_i], [0, 1, -b_i]], from weighted sums
    sw, swa, swb = weights.sum(1), (weights * a).sum(1), (weights * b).sum(1)
    swr = (weights * (a * a + b * b)).sum(1)
    zero = torch.zeros_like(sw)
    H = torch.stack(
        (torch.stack((sw, zero, -swa), -1), torch.stack((zero, sw, -swb), -1), torch.stack((-swa, -swb, swr), -1)),
        dim=-2,
    )
    wc1, wc2 = (weights * c1).sum(1), (weights * c2).sum(1)
    Atc = torch.stack((wc1, wc2, -(weights * (a * c1 + b * c2)).sum(1)), dim=-1)
    ok = ((weights > 0).sum(1) >= _MIN_POINTS) & (
        torch.linalg.det(H).abs() > 1e-12 * H.diagonal(dim1=1, dim2=2).sum(1) ** 3
    )
    t, ok = _solve3(H, Atc, ok)
    for _ in range(steps):
        cam = Y + t[:, None, :]
        jac, in_front = pixel_jacobian(cam, K)
        err = project_points(cam, K)[0] - points_2d
        step_w = torch.where(in_front, weights, torch.zeros_like(weights))
        if robust_px is not None:
            norm = torch.linalg.vector_norm(err, dim=-1).clamp_min(1e-12)
            step_w = step_w * torch.where(norm > robust_px, robust_px / norm, torch.ones_like(norm))
        jw = jac * step_w[..., None, None]  # (B, N, 2, 3); einsum contracts points and pixels in one product
        H = torch.einsum("bnki,bnkj->bij", jw, jac)
        g = torch.einsum("bnki,bnk->bi", jw, err)
        step, ok = _solve3(H, g, ok & torch.isfinite(H).flatten(1).all(1))
        t = t - torch.where(ok[:, None], step, torch.zeros_like(step))
    ok = ok & torch.isfinite(t).all(1) & (t[:, 2] > 0)
    return torch.where(ok[:, None], t, torch.full_like(t, float("nan")))


def dense_fit_translation(
    R_allo: Tensor,
    t_init: Tensor,
    nocs: Tensor,
    mask: Tensor,
    extents: Tensor,
    K: Tensor,
    roi_center: Tensor,
    roi_size: Tensor,
    *,
    mask_threshold: float = 0.5,
    robust_px: float | None = 2.0,
    rounds: int = 4,
    steps: int = 5,
) -> PoseResult:
    r"""A learned allocentric rotation with the translation fitted to dense NOCS (the ``"hybrid"`` solver).

    The cells with ``mask > mask_threshold`` give correspondences (:func:`dense_correspondences`),
    each weighted by its mask value (the predicted coverage). An allocentric rotation is egocentric
    only for a given translation (:func:`~pppkit.geometry.allocentric_to_egocentric`), so ``rounds``
    times: the egocentric rotation from the current translation, then :func:`fit_translation` with
    that rotation held fixed; ``t_init`` (e.g. Patch-PnP's SITE translation) starts it. An ROI with
    fewer than 2 cells or a singular or behind-camera fit is returned failed (NaN pose).

    Args:
        R_allo: allocentric rotations of shape :math:`(B, 3, 3)`.
        t_init: initial translations of shape :math:`(B, 3)` (metres, :math:`t_z > 0`).
        nocs: NOCS maps of shape :math:`(B, 3, s, s)` in [0, 1].
        mask: mask probabilities (predicted coverage) or {0, 1} of shape :math:`(B, 1, s, s)`.
        extents: object extents of shape :math:`(B, 3)` (metres).
        K: full-image intrinsics of shape :math:`(B, 3, 3)`.
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        mask_threshold: cells with ``mask`` above it are used, in ``[0, 1)``.
        robust_px: Huber threshold of the fit in pixels (``None``: plain least squares).
        rounds: rotation/translation alternations (at least 1); each shrinks the error of the
            start about 15-fold on an object 20° off the optical axis.
        steps: Gauss–Newton steps of each fit.

    Returns:
        :class:`PoseResult` (egocentric, in ``K``); ``inliers`` = cells used, ``residual`` = their
        mean reprojection error (pixels).

    Example:
        >>> from pppkit.geometry import egocentric_to_allocentric, render_box_nocs
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
        >>> R = torch.tensor([[[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0], [0.48, 0.64, 0.6]]], dtype=torch.float64)
        >>> t = torch.tensor([[0.05, 0.02, 0.8]], dtype=torch.float64)
        >>> extents = torch.tensor([[0.2, 0.15, 0.1]], dtype=torch.float64)
        >>> center, size = torch.tensor([[351.0, 252.0]], dtype=torch.float64), torch.tensor([220.0], dtype=torch.float64)
        >>> nocs, mask = render_box_nocs(R, t, extents, K, center, size, 64)
        >>> res = dense_fit_translation(egocentric_to_allocentric(R, t), t * 1.1, nocs, mask, extents, K, center, size)
        >>> bool(res.success), torch.allclose(res.t, t, atol=1e-6)
        (True, True)
    """
    check_shape(R_allo, "R_allo", ("B", 3, 3))
    check_shape(t_init, "t_init", ("B", 3))
    points_3d, points_2d = dense_correspondences(nocs, extents, roi_center, roi_size)
    size = nocs.shape[-1]
    check_shape(mask, "mask", (nocs.shape[0], 1, size, size))
    check_batch({"R_allo": R_allo, "t_init": t_init, "nocs": nocs, "K": K})
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    start = time.perf_counter()
    weights = coverage_weights(mask, mask_threshold).to(points_3d)
    t = t_init.to(points_3d)
    for _ in range(rounds):
        # a failed fit stays NaN: its rotation is NaN too and the next fit fails as well
        R = allocentric_to_egocentric(R_allo.to(points_3d), t)
        t = fit_translation(R, points_3d, points_2d, K, weights, steps=steps, robust_px=robust_px)
    R = allocentric_to_egocentric(R_allo.to(points_3d), t)
    success = torch.isfinite(t).all(1) & torch.isfinite(R).flatten(1).all(1)
    used = (weights > 0).sum(1)
    errors = reprojection_errors(R, torch.nan_to_num(t), points_3d, points_2d, K.to(points_3d))
    residual = (errors * (weights > 0)).sum(1) / used.clamp_min(1)
    nan = torch.full_like(residual, float("nan"))
    return PoseResult(
        R=torch.where(success[:, None, None], R, nan[:, None, None]),
        t=torch.where(success[:, None], t, nan[:, None]),
        success=success,
        inliers=torch.where(success, used, torch.zeros_like(used)),
        residual=torch.where(success, residual, nan),
        time_ms=torch.full_like(residual, 1e3 * (time.perf_counter() - start) / max(len(residual), 1)),
    )
