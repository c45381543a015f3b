"""Differentiable PnP: kornia's weighted DLT plus Gauss–Newton refinement of the reprojection error."""

from __future__ import annotations

import time

import torch
from kornia.geometry.calibration import solve_pnp_dlt
from kornia.geometry.conversions import axis_angle_to_rotation_matrix
from torch import Tensor

from pppkit._checks import check_batch, check_floating, check_shape
from pppkit.geometry.points import project_points, transform_points
from pppkit.pnp.result import PoseResult

__all__ = ["dlt_pnp", "gauss_newton_refine", "reprojection_errors"]

_MIN_DLT_POINTS = 6


def _project(R: Tensor, t: Tensor, points_3d: Tensor, K: Tensor) -> tuple[Tensor, Tensor]:
    """Camera-frame points (B, N, 3) and their pixels (B, N, 2) (behind the camera: divided by z = 1)."""
    cam = transform_points(R, t, points_3d)
    return cam, project_points(cam, K)[0]


def pixel_jacobian(cam: Tensor, K: Tensor) -> tuple[Tensor, Tensor]:
    """Jacobian of the pixel :math:`(u, v)` with respect to the camera-frame point, and which points are in front.

    With :math:`u = (f_x x + s y) / z + c_x`, :math:`v = f_y y / z + c_y` (``K`` upper triangular).
    Points at or behind :math:`z = 10^{-9}` get the Jacobian of :math:`z = 1` and ``False``.

    Args:
        cam: camera-frame points of shape :math:`(B, N, 3)`.
        K: intrinsics of shape :math:`(B, 3, 3)`.

    Returns:
        The Jacobian of shape :math:`(B, N, 2, 3)` and the in-front flags of shape :math:`(B, N)`.
    """
    fx, skew, fy = K[:, 0, 0, None], K[:, 0, 1, None], K[:, 1, 1, None]
    x, y, z = cam.unbind(-1)
    in_front = z > 1e-9
    z = torch.where(in_front, z, torch.ones_like(z))
    zero = torch.zeros_like(z)
    jac = torch.stack(
        (
            torch.stack((fx / z, skew / z, -(fx * x + skew * y) / z**2), dim=-1),
            torch.stack((zero, fy / z, -fy * y / z**2), dim=-1),
        ),
        dim=-2,
    )
    return jac, in_front


def reprojection_errors(R: Tensor, t: Tensor, points_3d: Tensor, points_2d: Tensor, K: Tensor) -> Tensor:
    """Pixel distances between projected model points and their observations.

    Args:
        R: rotations of shape :math:`(B, 3, 3)`.
        t: translations of shape :math:`(B, 3)`.
        points_3d: model points of shape :math:`(B, N, 3)`.
        points_2d: pixels of shape :math:`(B, N, 2)`.
        K: intrinsics of shape :math:`(B, 3, 3)`.

    Returns:
        Errors of shape :math:`(B, N)` (pixels).

    Example:
        >>> K = torch.eye(3)[None]
        >>> reprojection_errors(torch.eye(3)[None], torch.tensor([[0.0, 0.0, 1.0]]),
        ...                     torch.zeros(1, 1, 3), torch.tensor([[[3.0, 4.0]]]), K)
        tensor([[5.]])
    """
    _, proj = _project(R, t, points_3d, K)
    return torch.linalg.vector_norm(proj - points_2d, dim=-1)


def gauss_newton_refine(
    R: Tensor,
    t: Tensor,
    points_3d: Tensor,
    points_2d: Tensor,
    K: Tensor,
    weights: Tensor | None = None,
    steps: int = 5,
) -> tuple[Tensor, Tensor]:
    r"""Refine poses by Gauss–Newton on the weighted reprojection error (batched, differentiable).

    Minimises :math:`\sum_i w_i^2 \|\pi(K(R X_i + t)) - x_i\|^2` with the analytic Jacobian; each step solves
    the 6×6 normal equations (a tiny relative damping keeps them invertible) and updates
    :math:`R \leftarrow \exp([\omega]_\times) R` (kornia's axis-angle map), :math:`t \leftarrow t + \delta t`.
    Points behind the camera are given zero weight; an element whose normal equations are singular
    or have no finite solution (e.g. fewer than 3 weighted points, a NaN correspondence) keeps its
    pose for that step instead of failing the batch.
    ``K`` must be upper triangular (``K[2] = (0, 0, 1)``).

    Args:
        R: initial rotations of shape :math:`(B, 3, 3)`.
        t: initial translations of shape :math:`(B, 3)`.
        points_3d: model points of shape :math:`(B, N, 3)`.
        points_2d: pixels of shape :math:`(B, N, 2)`.
        K: intrinsics of shape :math:`(B, 3, 3)`.
        weights: per-point weights of shape :math:`(B, N)`; ones when ``None``.
        steps: number of Gauss–Newton steps.

    Returns:
        Refined ``R`` of shape :math:`(B, 3, 3)` and ``t`` of shape :math:`(B, 3)`.

    Example:
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
        >>> X = torch.rand(1, 20, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 0.5
        >>> t = torch.tensor([[0.0, 0.0, 2.0]], dtype=torch.float64)
        >>> x = (X + t[:, None]) @ K[0].T; x = x[..., :2] / x[..., 2:]  # pixels of the true pose
        >>> R0 = axis_angle_to_rotation_matrix(torch.tensor([[0.05, -0.03, 0.02]], dtype=torch.float64))
        >>> R1, t1 = gauss_newton_refine(R0, t + 0.02, X, x, K, steps=5)
        >>> torch.allclose(R1, torch.eye(3, dtype=torch.float64)), torch.allclose(t1, t)
        (True, True)
    """
    check_shape(R, "R", ("B", 3, 3))
    check_shape(t, "t", ("B", 3))
    check_shape(points_3d, "points_3d", ("B", "N", 3))
    check_shape(points_2d, "points_2d", (points_3d.shape[0], points_3d.shape[1], 2))
    check_shape(K, "K", ("B", 3, 3))
    check_batch({"R": R, "t": t, "points_3d": points_3d, "K": K})
    w2 = torch.ones_like(points_3d[..., 0]) if weights is None else weights.to(points_3d) ** 2
    eye6 = torch.eye(6, dtype=points_3d.dtype, device=points_3d.device)
    for _ in range(steps):
        cam, proj = _project(R, t, points_3d, K)
        err = proj - points_2d  # (B, N, 2)
        j_cam, in_front = pixel_jacobian(cam, K)
        zero = torch.zeros_like(cam[..., 0])
        rx, ry, rz = (cam - t[:, None, :]).unbind(-1)  # R X
        # d(camera point)/d(omega) = -[R X]_x for the left update exp([omega]_x) R
        minus_skew = torch.stack(
            (
                torch.stack((zero, rz, -ry), dim=-1),
                torch.stack((-rz, zero, rx), dim=-1),
                torch.stack((ry, -rx, zero), dim=-1),
            ),
            dim=-2,
        )
        jac = torch.cat((j_cam @ minus_skew, j_cam), dim=-1)  # (B, N, 2, 6)
        w = torch.where(in_front, w2, torch.zeros_like(w2))[..., None, None]
        jtw = (jac * w).transpose(-1, -2)  # (B, N, 6, 2)
        hessian = (jtw @ jac).sum(1)
        gradient = (jtw @ err[..., None]).sum(1)[..., 0]
        damping = 1e-9 * hessian.diagonal(dim1=-2, dim2=-1).mean(-1).clamp_min(1e-12)
        delta, info = torch.linalg.solve_ex(hessian + damping[:, None, None] * eye6, -gradient[..., None])
        # an element whose normal equations are singular or non-finite keeps its pose
        solved = (info == 0)[:, None] & torch.isfinite(delta[..., 0]).all(1, keepdim=True)
        delta = torch.where(solved, delta[..., 0], torch.zeros_like(delta[..., 0]))
        R = axis_angle_to_rotation_matrix(delta[:, :3]) @ R
        t = t + delta[:, 3:]
    return R, t


def _dlt(points_3d: Tensor, points_2d: Tensor, K: Tensor, weights: Tensor | None) -> Tensor | None:
    """kornia DLT ``[R | t]`` (B, 3, 4), or ``None`` where kornia rejects the points as degenerate."""
    try:
        return solve_pnp_dlt(points_3d, points_2d, K, weights=weights)
    except AssertionError:  # kornia's planarity / collinearity check
        return None


def dlt_pnp(
    points_3d: Tensor,
    points_2d: Tensor,
    K: Tensor,
    weights: Tensor | None = None,
    *,
    refine_steps: int = 0,
) -> PoseResult:
    r"""Differentiable PnP: kornia's (weighted) DLT, optionally refined by Gauss–Newton steps.

    Not robust to outliers: use weights (e.g. predicted confidences) or :func:`~pppkit.pnp.ransac_pnp`.
    Weights scale each point's residual (as kornia scales its rows of the DLT system); a zero weight
    removes the point. An element with fewer than 6 non-zero weights, points kornia rejects as planar /
    collinear, or a non-finite pose or one behind the camera is returned failed (NaN pose); the batch
    is solved together and falls back to one element at a time only when kornia rejects it.

    Args:
        points_3d: model points of shape :math:`(B, N, 3)` (metres).
        points_2d: pixels of shape :math:`(B, N, 2)`.
        K: intrinsics of shape :math:`(B, 3, 3)`.
        weights: non-negative weights of shape :math:`(B, N)`; ones when ``None``.
        refine_steps: Gauss–Newton steps after the DLT (see :func:`gauss_newton_refine`).

    Returns:
        :class:`PoseResult` (``R``, ``t`` differentiable w.r.t. the inputs; ``inliers`` = points used,
        ``residual`` = their mean reprojection error).

    Example:
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
        >>> X = torch.rand(1, 30, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 0.5
        >>> t = torch.tensor([[0.0, 0.1, 2.0]], dtype=torch.float64)
        >>> x = (X + t[:, None]) @ K[0].T
        >>> res = dlt_pnp(X, x[..., :2] / x[..., 2:], K, refine_steps=2)
        >>> bool(res.success), torch.allclose(res.t, t), int(res.inliers)
        (True, True, 30)
    """
    check_floating(check_shape(points_3d, "points_3d", ("B", "N", 3)), "points_3d")
    check_shape(points_2d, "points_2d", (points_3d.shape[0], points_3d.shape[1], 2))
    check_shape(K, "K", ("B", 3, 3))
    batch = check_batch({"points_3d": points_3d, "K": K})
    if weights is not None:
        check_shape(weights, "weights", tuple(points_3d.shape[:2]))
        if bool((weights < 0).any()):
            raise ValueError("weights must be non-negative")
    if refine_steps < 0:
        raise ValueError(f"refine_steps must be >= 0, got {refine_steps}")
    start = time.perf_counter()
    if points_3d.shape[1] < _MIN_DLT_POINTS:
        return PoseResult.failed(batch, dtype=points_3d.dtype, device=points_3d.device)
    used = (weights != 0) if weights is not None else torch.ones_like(points_3d[..., 0], dtype=torch.bool)
    count = used.sum(1)
    enough = count >= _MIN_DLT_POINTS
    # Elements with too few points get a harmless stand-in (all weights one) and are marked failed.
    safe_w = None if weights is None else torch.where(enough[:, None], weights, torch.ones_like(weights))
    Rt = _dlt(points_3d, points_2d, K, safe_w)
    if Rt is None:
        rows = []
        for b in range(batch):
            w_b = None if safe_w is None else safe_w[b : b + 1]
            one = _dlt(points_3d[b : b + 1], points_2d[b : b + 1], K[b : b + 1], w_b)
            if one is None:
                enough = enough.clone()
                enough[b] = False
                one = torch.full((1, 3, 4), float("nan"), dtype=points_3d.dtype, device=points_3d.device)
            rows.append(one)
        Rt = torch.cat(rows)
    R, t = Rt[:, :, :3], Rt[:, :, 3]
    if refine_steps:
        R, t = gauss_newton_refine(R, t, points_3d, points_2d, K, safe_w, steps=refine_steps)
    errors = reprojection_errors(R, t, points_3d, points_2d, K)
    residual = (errors * used).sum(1) / count.clamp_min(1)
    finite = torch.isfinite(R).flatten(1).all(1) & torch.isfinite(t).all(1) & torch.isfinite(residual)
    success = enough & finite & (t[:, 2] > 0)
    nan = torch.full_like(t[:, 0], float("nan"))
    elapsed = torch.full_like(nan, 1e3 * (time.perf_counter() - start) / max(batch, 1))
    return PoseResult(
        R=torch.where(success[:, None, None], R, nan[:, None, None]),
        t=torch.where(success[:, None], t, nan[:, None]),
        success=success,
        inliers=torch.where(success, count, torch.zeros_like(count)),
        residual=torch.where(success, residual, nan),
        time_ms=elapsed,
    )
