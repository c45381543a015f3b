"""BOP pose errors MSSD and MSPD (minimum over symmetries of the maximum distance) and average recall."""

from __future__ import annotations

import math

import torch
from torch import Tensor

from pppkit._checks import check_pose_pair, check_shape
from pppkit.geometry.points import project_points

__all__ = ["MSPD_THRESHOLDS", "MSSD_THRESHOLDS", "average_recall", "mspd", "mssd"]

#: BOP MSSD thresholds as fractions of the object diameter (0.05 .. 0.5).
MSSD_THRESHOLDS = tuple(round(0.05 * i, 2) for i in range(1, 11))
#: BOP MSPD thresholds in pixels for a 640 px wide image (5 .. 50), scaled by ``width / 640``.
MSPD_THRESHOLDS = tuple(5.0 * i for i in range(1, 11))

_CHUNK_ELEMENTS = 1 << 24
# MSPD pruning: symmetries evaluated in full per sample, and the point subset giving the lower bounds.
_MSPD_CANDIDATES = 16
_MSPD_SUBSET = 64


def _symmetric_gt_poses(R_gt: Tensor, t_gt: Tensor, sym_R: Tensor, sym_t: Tensor) -> tuple[Tensor, Tensor]:
    """Ground-truth poses under each symmetry: ``(R S_m, R s_m + t)`` -> (B, M, 3, 3), (B, M, 3)."""
    R_s = R_gt.unsqueeze(1) @ sym_R
    t_s = (R_gt.unsqueeze(1) @ sym_t.unsqueeze(-1))[..., 0] + t_gt.unsqueeze(1)
    return R_s, t_s


def _quadratic_features(points: Tensor) -> Tensor:
    """φ(x) = (x², y², z², xy, xz, yz, x, y, z, 1) (B, P, 10): ‖A x + a‖² is linear in φ(x)."""
    x, y, z = points.unbind(-1)
    return torch.stack([x * x, y * y, z * z, x * y, x * z, y * z, x, y, z, torch.ones_like(x)], -1)


def _quadratic_weights(A: Tensor, a: Tensor) -> Tensor:
    """Weights w (..., 10) with φ(x)·w = ‖A x + a‖² for A (..., 3, 3), a (..., 3)."""
    G = A.transpose(-1, -2) @ A
    h = (A.transpose(-1, -2) @ a.unsqueeze(-1))[..., 0]
    c = (a * a).sum(-1, keepdim=True)
    return torch.cat(
        [
            G[..., 0, 0:1],
            G[..., 1, 1:2],
            G[..., 2, 2:3],
            2 * G[..., 0, 1:2],
            2 * G[..., 0, 2:3],
            2 * G[..., 1, 2:3],
            2 * h,
            c,
        ],
        -1,
    )


def _symmetries(R_gt: Tensor, sym_R: Tensor | None, sym_t: Tensor | None) -> tuple[Tensor, Tensor]:
    B = R_gt.shape[0]
    if sym_R is None:
        if sym_t is not None:
            raise ValueError("sym_t given without sym_R")
        sym_R = torch.eye(3, dtype=R_gt.dtype, device=R_gt.device).expand(B, 1, 3, 3)
    check_shape(sym_R, "sym_R", (B, None, 3, 3), optional=True)
    if sym_t is None:
        sym_t = sym_R.new_zeros(B, sym_R.shape[1], 3)
    check_shape(sym_t, "sym_t", (B, sym_R.shape[1], 3), optional=True)
    return sym_R, sym_t


def mssd(
    R_pred: Tensor,
    t_pred: Tensor,
    R_gt: Tensor,
    t_gt: Tensor,
    points: Tensor,
    sym_R: Tensor | None = None,
    sym_t: Tensor | None = None,
) -> Tensor:
    r"""Maximum Symmetry-aware Surface Distance (BOP): ``min_m max_x ‖(R̂x + t̂) − (R(S_m x + s_m) + t)‖₂``.

    Args:
        R_pred: predicted rotations (B, 3, 3).
        t_pred: predicted translations (B, 3), metres.
        R_gt: ground-truth rotations (B, 3, 3).
        t_gt: ground-truth translations (B, 3).
        points: model points (B, P, 3) (BOP uses the mesh vertices).
        sym_R: symmetry rotations (B, M, 3, 3) with the identity (``None``: identity only).
        sym_t: symmetry translations (B, M, 3), metres (``None``: zeros).

    Returns:
        (B,) metres.

    Example:
        >>> pts = torch.tensor([[[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]]])
        >>> flip = torch.diag(torch.tensor([-1.0, -1.0, 1.0]))[None]
        >>> t = torch.zeros(1, 3)
        >>> mssd(flip, t, torch.eye(3)[None], t, pts), mssd(flip, t, torch.eye(3)[None], t, pts, torch.stack([torch.eye(3), flip[0]])[None])
        (tensor([0.2000]), tensor([0.]))
    """
    B = check_pose_pair(R_pred, t_pred, R_gt, t_gt, points)
    sym_R, sym_t = _symmetries(R_gt, sym_R, sym_t)
    R_s, t_s = _symmetric_gt_poses(R_gt, t_gt, sym_R, sym_t)
    A = R_pred.unsqueeze(1) - R_s  # (B, M, 3, 3): pred − gt_m = A x + a
    a = t_pred.unsqueeze(1) - t_s
    # Pick the symmetry with one (P, 10) x (10, M) product per sample (squared distance is
    # quadratic in x), then evaluate the chosen one directly, so the value itself is exact.
    with torch.no_grad():
        phi = _quadratic_features(points)
        w = _quadratic_weights(A, a).transpose(1, 2)  # (B, 10, M)
        chunk = max(1, _CHUNK_ELEMENTS // max(1, B * points.shape[1]))
        worst = [(phi @ w[..., i : i + chunk]).amax(dim=1) for i in range(0, w.shape[-1], chunk)]  # (B, m) each
        best = torch.cat(worst, dim=1).argmin(dim=1)
    idx = torch.arange(B, device=points.device)
    diff = points @ A[idx, best].transpose(1, 2) + a[idx, best].unsqueeze(1)
    return torch.linalg.vector_norm(diff, dim=-1).amax(dim=1)


def mspd(
    R_pred: Tensor,
    t_pred: Tensor,
    R_gt: Tensor,
    t_gt: Tensor,
    points: Tensor,
    sym_R: Tensor | None,
    sym_t: Tensor | None,
    K: Tensor,
    *,
    max_error: float | None = None,
) -> Tensor:
    r"""Maximum Symmetry-aware Projection Distance (BOP): ``min_m max_x ‖π(R̂x + t̂) − π(R(S_m x + s_m) + t)‖₂``.

    A symmetry under which a point projects from ``z ≤ 0`` (no valid projection) gives ``inf``.
    Large symmetry sets are pruned exactly: bounds from 64 points pick 16 candidates, and a sample
    falls back to all symmetries when an unevaluated bound is below the best value found.

    Args:
        R_pred, t_pred, R_gt, t_gt, points, sym_R, sym_t: as in :func:`mssd`.
        K: intrinsics (B, 3, 3).
        max_error: when given, values above it are only guaranteed to be above it (the fallback
            is skipped once every remaining symmetry is known to exceed it); values below are exact.
            Recall at thresholds ≤ ``max_error`` is unaffected.

    Returns:
        (B,) pixels.

    Example:
        >>> K = torch.tensor([[[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]])
        >>> pts = torch.tensor([[[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]]])
        >>> flip = torch.diag(torch.tensor([-1.0, -1.0, 1.0]))[None]
        >>> t = torch.tensor([[0.0, 0.0, 1.0]])
        >>> mspd(flip, t, torch.eye(3)[None], t, pts, None, None, K)
        tensor([100.])
    """
    B = check_pose_pair(R_pred, t_pred, R_gt, t_gt, points)
    check_shape(K, "K", (B, 3, 3))
    sym_R, sym_t = _symmetries(R_gt, sym_R, sym_t)
    uv_pred, ok_pred = project_points(points @ R_pred.transpose(1, 2) + t_pred.unsqueeze(1), K)
    R_s, t_s = _symmetric_gt_poses(R_gt, t_gt, sym_R, sym_t)
    KR = K.unsqueeze(1) @ R_s  # homogeneous pixels K (R_s x + t_s): one product per sample
    Kt = (K.unsqueeze(1) @ t_s.unsqueeze(-1))[..., 0]
    M, P = sym_R.shape[1], points.shape[1]
    if M <= _MSPD_CANDIDATES or P <= _MSPD_SUBSET:
        return _proj_max_sq(points, uv_pred, ok_pred, KR, Kt).amin(dim=1).sqrt()
    # Exact pruning: the maximum over a point subset is a lower bound of each symmetry's error;
    # evaluate the candidates with the smallest bounds fully, and fall back to all symmetries
    # for samples where an unevaluated bound is below the best full value found.
    sub = _extreme_points(points, _MSPD_SUBSET // 2)  # (B, S): the maximum of a convex distance sits on the hull
    bound, order = _proj_max_sq(_take(points, sub), _take(uv_pred, sub), _take(ok_pred, sub), KR, Kt).sort(dim=1)
    cand = order[:, :_MSPD_CANDIDATES]
    idx = torch.arange(B, device=points.device).unsqueeze(1)
    best = _proj_max_sq(points, uv_pred, ok_pred, KR[idx, cand], Kt[idx, cand]).amin(dim=1)
    rest = bound[:, _MSPD_CANDIDATES]  # smallest bound not evaluated in full
    unsure = rest < best
    if max_error is not None:
        # Every unevaluated symmetry exceeds max_error: the minimum does too, whatever it is.
        unsure &= rest <= max_error**2
    unsure = unsure.nonzero().squeeze(1)
    if unsure.numel():
        best[unsure] = _proj_max_sq(points[unsure], uv_pred[unsure], ok_pred[unsure], KR[unsure], Kt[unsure]).amin(
            dim=1
        )
    return best.sqrt()


def _take(x: Tensor, idx: Tensor) -> Tensor:
    """Per-sample rows ``x[b, idx[b]]`` of x (B, P, ...) for idx (B, S)."""
    return torch.gather(x, 1, idx.view(*idx.shape, *([1] * (x.ndim - 2))).expand(-1, -1, *x.shape[2:]))


def _extreme_points(points: Tensor, num_dirs: int) -> Tensor:
    """Indices (B, 2 num_dirs) of the extreme points of each cloud along ``num_dirs`` fixed directions."""
    i = torch.arange(num_dirs, dtype=points.dtype, device=points.device) + 0.5
    z = 1.0 - 2.0 * i / num_dirs  # Fibonacci sphere
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    r = (1.0 - z * z).sqrt()
    dirs = torch.stack([r * phi.cos(), r * phi.sin(), z], -1)
    proj = points @ dirs.T  # (B, P, num_dirs)
    return torch.cat([proj.argmax(dim=1), proj.argmin(dim=1)], dim=1)


def _proj_max_sq(points: Tensor, uv_pred: Tensor, ok_pred: Tensor, KR: Tensor, Kt: Tensor) -> Tensor:
    """max over points of the squared pixel distance for each ground-truth pose ``(KR, Kt)`` (B, m, ...) -> (B, m)."""
    B, P = points.shape[:2]
    uv_pred, ok_pred = uv_pred.unsqueeze(2), ok_pred.unsqueeze(2)  # (B, P, 1, ...)
    chunk = max(1, _CHUNK_ELEMENTS // max(1, B * P * 3))
    out = []
    for start in range(0, KR.shape[1], chunk):
        m = KR[:, start : start + chunk].shape[1]
        h = (points @ KR[:, start : start + chunk].reshape(B, 3 * m, 3).transpose(1, 2)).view(B, P, m, 3)
        h = h + Kt[:, start : start + chunk].unsqueeze(1)
        z = h[..., 2:]
        ok = (z[..., 0] > 0) & ok_pred
        sq = (h[..., :2] / torch.where(z > 0, z, torch.ones_like(z)) - uv_pred).square_().sum(-1)
        out.append(sq.masked_fill_(~ok, math.inf).amax(dim=1))
    return torch.cat(out, dim=1)


def average_recall(errors: Tensor, thresholds: Tensor, success: Tensor | None = None) -> float:
    """BOP average recall: the fraction of ``error < threshold`` averaged over thresholds (failures miss).

    Args:
        errors: (N,) errors.
        thresholds: (T,) shared thresholds or (N, T) per-sample thresholds (e.g. ``k · diameter``).
        success: (N,) bool; ``False`` counts as a miss.

    Returns:
        recall in [0, 1]; NaN for N = 0.

    Example:
        >>> average_recall(torch.tensor([0.5, 2.0]), torch.tensor([1.0, 3.0]))
        0.75
    """
    check_shape(errors, "errors", (None,))
    check_shape(success, "success", (errors.shape[0],), optional=True)
    if thresholds.ndim == 1:
        thresholds = thresholds.unsqueeze(0)
    check_shape(thresholds, "thresholds", (None, None))
    if thresholds.shape[0] not in (1, errors.shape[0]):
        raise ValueError(f"thresholds: expected (T,) or ({errors.shape[0]}, T), got {tuple(thresholds.shape)}")
    if errors.shape[0] == 0:
        return math.nan
    hit = errors.unsqueeze(1) < thresholds.to(errors)
    if success is not None:
        hit = hit & success.to(torch.bool).unsqueeze(1)
    return float(hit.to(torch.float64).mean())
