"""Pose errors: ADD, ADD-S, ADD(-S), rotation/translation errors, n°m cm, 2D projection error, recall."""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from pppkit._checks import check_pose_pair, check_shape
from pppkit.geometry.points import project_points, transform_points

__all__ = [
    "add",
    "add_or_adds",
    "add_s",
    "adds_recall",
    "projection_error",
    "rotation_error",
    "translation_error",
    "within_deg_cm",
]

# Elements of one (B, chunk, P) distance block in the exact nearest-neighbour search.
_CHUNK_ELEMENTS = 1 << 24
# On CPU a KD-tree (O(P log P)) beats the exact O(P^2) search from about this many points (measured, docs/metrics.md).
KDTREE_MIN_POINTS = 256


def add(R_pred: Tensor, t_pred: Tensor, R_gt: Tensor, t_gt: Tensor, points: Tensor) -> Tensor:
    r"""ADD: mean distance between corresponding model points, ``mean_x ‖(R̂x + t̂) − (Rx + t)‖₂``.

    Args:
        R_pred: predicted rotations (B, 3, 3).
        t_pred: predicted translations (B, 3), metres.
        R_gt: ground-truth rotations (B, 3, 3).
        t_gt: ground-truth translations (B, 3).
        points: model points (B, P, 3), metres.

    Returns:
        (B,) metres (NaN where the prediction is NaN, e.g. a failed PnP).

    Example:
        >>> pts = torch.tensor([[[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]]])
        >>> R = torch.eye(3)[None]
        >>> add(R, torch.tensor([[0.0, 0.0, 0.51]]), R, torch.tensor([[0.0, 0.0, 0.5]]), pts)
        tensor([0.0100])
    """
    check_pose_pair(R_pred, t_pred, R_gt, t_gt, points)
    # Centre on the ground-truth translation first: smaller magnitudes, less rounding.
    pred = transform_points(R_pred, t_pred - t_gt, points)
    return torch.linalg.vector_norm(pred - transform_points(R_gt, None, points), dim=-1).mean(-1)


def _nn_torch(query: Tensor, ref: Tensor, chunk_elements: int) -> Tensor:
    """Exact distance from each query point (B, Q, 3) to its nearest ref point (B, P, 3) -> (B, Q)."""
    B, Q, _ = query.shape
    P = ref.shape[1]
    chunk = max(1, chunk_elements // max(1, B * P))
    out = []
    for start in range(0, Q, chunk):
        q = query[:, start : start + chunk]
        # cdist's matrix-product form is fast but rounds near zero; it only picks the neighbour,
        # whose distance is then recomputed exactly.
        idx = torch.cdist(q, ref).argmin(dim=-1)  # (B, c)
        nearest = torch.gather(ref, 1, idx.unsqueeze(-1).expand(-1, -1, 3))
        out.append(torch.linalg.vector_norm(q - nearest, dim=-1))
    return torch.cat(out, dim=1)


def _nn_kdtree(query: Tensor, ref: Tensor) -> Tensor:
    out = torch.full(query.shape[:2], math.nan, dtype=query.dtype, device=query.device)
    q_np = query.detach().cpu().to(torch.float64).numpy()
    r_np = ref.detach().cpu().to(torch.float64).numpy()
    for b in range(query.shape[0]):  # one tree per sample
        if np.isfinite(r_np[b]).all() and np.isfinite(q_np[b]).all():
            dist, _ = cKDTree(r_np[b]).query(q_np[b], k=1)
            out[b] = torch.from_numpy(dist).to(out)
    return out


def add_s(
    R_pred: Tensor,
    t_pred: Tensor,
    R_gt: Tensor,
    t_gt: Tensor,
    points: Tensor,
    *,
    method: str = "auto",
    chunk_elements: int = _CHUNK_ELEMENTS,
) -> Tensor:
    r"""ADD-S: mean over ground-truth points of the distance to the nearest predicted point.

    ``mean_{x} min_{y} ‖(Rx + t) − (R̂y + t̂)‖₂`` (BOP ``adi``: nearest estimated point for each
    ground-truth point). Exact in both paths.

    Args:
        R_pred: predicted rotations (B, 3, 3).
        t_pred: predicted translations (B, 3).
        R_gt: ground-truth rotations (B, 3, 3).
        t_gt: ground-truth translations (B, 3).
        points: model points (B, P, 3).
        method: ``"torch"`` (exact search in chunks of ``chunk_elements`` distances, any device,
            differentiable), ``"kdtree"`` (scipy ``cKDTree`` per sample, no gradient) or ``"auto"``
            (KD-tree on CPU without gradient from :data:`KDTREE_MIN_POINTS` points, else torch).
        chunk_elements: memory bound of the torch path (elements of one distance block).

    Returns:
        (B,) metres; NaN where the prediction is not finite.

    Example:
        >>> import math
        >>> a = torch.linspace(0, 2 * math.pi, 9)[:-1]
        >>> ring = torch.stack([0.1 * a.cos(), 0.1 * a.sin(), torch.zeros(8)], -1)[None]
        >>> Rz = torch.tensor([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])  # 90 deg: a symmetry of the ring
        >>> t = torch.tensor([[0.0, 0.0, 0.5]])
        >>> float(add_s(Rz, t, torch.eye(3)[None], t, ring)) < 1e-7, round(float(add(Rz, t, torch.eye(3)[None], t, ring)), 4)
        (True, 0.1414)
    """
    check_pose_pair(R_pred, t_pred, R_gt, t_gt, points)
    if method not in ("auto", "torch", "kdtree"):
        raise ValueError(f"method must be 'auto', 'torch' or 'kdtree', got {method!r}")
    pred = transform_points(R_pred, t_pred - t_gt, points)
    gt = transform_points(R_gt, None, points)
    if method == "auto":
        grad = torch.is_grad_enabled() and (pred.requires_grad or gt.requires_grad)
        method = (
            "kdtree" if points.device.type == "cpu" and not grad and points.shape[1] >= KDTREE_MIN_POINTS else "torch"
        )
    if method == "kdtree":
        return _nn_kdtree(gt, pred).mean(-1)
    return _nn_torch(gt, pred, chunk_elements).mean(-1)


def add_or_adds(
    R_pred: Tensor, t_pred: Tensor, R_gt: Tensor, t_gt: Tensor, points: Tensor, symmetric: Tensor, **adds_kwargs
) -> Tensor:
    """ADD(-S): ADD-S for symmetric objects, ADD otherwise.

    Args:
        R_pred, t_pred, R_gt, t_gt, points: as in :func:`add`.
        symmetric: (B,) bool.
        adds_kwargs: passed to :func:`add_s`.

    Returns:
        (B,) metres.

    Example:
        >>> import math
        >>> a = torch.linspace(0, 2 * math.pi, 9)[:-1]
        >>> ring = torch.stack([0.1 * a.cos(), 0.1 * a.sin(), torch.zeros(8)], -1)[None].repeat(2, 1, 1)
        >>> Rz = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).repeat(2, 1, 1)
        >>> t = torch.zeros(2, 3)
        >>> err = add_or_adds(Rz, t, torch.eye(3).repeat(2, 1, 1), t, ring, torch.tensor([True, False]))
        >>> [round(float(e), 4) for e in err]
        [0.0, 0.1414]
    """
    B = check_pose_pair(R_pred, t_pred, R_gt, t_gt, points)
    check_shape(symmetric, "symmetric", (B,))
    out = add(R_pred, t_pred, R_gt, t_gt, points)
    sym = symmetric.to(torch.bool)
    if sym.any():
        idx = sym.nonzero().squeeze(1)
        out = out.index_copy(0, idx, add_s(R_pred[idx], t_pred[idx], R_gt[idx], t_gt[idx], points[idx], **adds_kwargs))
    return out


def adds_recall(errors: Tensor, diameters: Tensor, k: float = 0.1, success: Tensor | None = None) -> float:
    """Fraction of estimates with ``error < k · diameter``; failures and NaN errors are misses.

    Args:
        errors: (N,) ADD / ADD-S / ADD(-S) errors, metres.
        diameters: (N,) object diameters, metres.
        k: threshold as a fraction of the diameter (0.1 in the paper).
        success: (N,) bool; ``False`` entries count as misses whatever their error.

    Returns:
        recall in [0, 1]; NaN for N = 0.

    Example:
        >>> adds_recall(torch.tensor([0.001, 0.02, 0.003, float("nan")]), torch.full((4,), 0.1),
        ...             success=torch.tensor([True, True, False, True]))
        0.25
    """
    check_shape(errors, "errors", (None,))
    check_shape(diameters, "diameters", (errors.shape[0],))
    check_shape(success, "success", (errors.shape[0],), optional=True)
    if errors.shape[0] == 0:
        return math.nan
    hit = errors < k * diameters.to(errors)
    if success is not None:
        hit = hit & success.to(torch.bool)
    return float(hit.to(torch.float64).mean())


def rotation_error(R_pred: Tensor, R_gt: Tensor, *, sym_R: Tensor | None = None) -> Tensor:
    r"""Geodesic rotation error ``acos(clip((tr(R̂ᵀR) − 1)/2, −1, 1))`` in degrees.

    Args:
        R_pred: predicted rotations (B, 3, 3).
        R_gt: ground-truth rotations (B, 3, 3).
        sym_R: optional symmetry rotations (B, M, 3, 3): the minimum over ``R S_m``.

    Returns:
        (B,) degrees in [0, 180]; gradients are finite everywhere (zero at 0° and 180°).

    Example:
        >>> Rz = torch.tensor([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
        >>> rotation_error(Rz, torch.eye(3)[None])
        tensor([90.])
    """
    check_shape(R_pred, "R_pred", (None, 3, 3))
    check_shape(R_gt, "R_gt", (R_pred.shape[0], 3, 3))
    check_shape(sym_R, "sym_R", (R_pred.shape[0], None, 3, 3), optional=True)
    gt = R_gt.unsqueeze(1) if sym_R is None else R_gt.unsqueeze(1) @ sym_R  # (B, M, 3, 3)
    trace = (R_pred.unsqueeze(1) * gt).sum(dim=(-1, -2))  # tr(R̂ᵀ G) = Σ R̂ ⊙ G
    cos = ((trace - 1.0) / 2.0).amax(dim=1)
    # acos has an infinite slope at ±1: there the (clipped) value is used without gradient.
    inside = cos.abs() < 1.0
    angle = torch.where(
        inside, torch.acos(torch.where(inside, cos, torch.zeros_like(cos))), torch.acos(cos.clamp(-1.0, 1.0)).detach()
    )
    return torch.rad2deg(angle)


def translation_error(t_pred: Tensor, t_gt: Tensor) -> Tensor:
    """Euclidean translation error ``‖t̂ − t‖₂`` (B,) in the input unit (metres).

    Example:
        >>> translation_error(torch.tensor([[0.03, 0.04, 0.5]]), torch.tensor([[0.0, 0.0, 0.5]]))
        tensor([0.0500])
    """
    check_shape(t_pred, "t_pred", (None, 3), optional=True)
    check_shape(t_gt, "t_gt", (t_pred.shape[0], 3), optional=True)
    return torch.linalg.vector_norm(t_pred - t_gt, dim=-1)


def within_deg_cm(
    R_pred: Tensor,
    t_pred: Tensor,
    R_gt: Tensor,
    t_gt: Tensor,
    deg: float = 5.0,
    cm: float = 5.0,
    *,
    sym_R: Tensor | None = None,
) -> Tensor:
    """n°m cm criterion (default 5°5cm): rotation error < ``deg`` and translation error < ``cm``.

    Returns:
        (B,) bool (False for NaN predictions).

    Example:
        >>> R = torch.eye(3)[None]
        >>> within_deg_cm(R, torch.tensor([[0.0, 0.0, 0.54]]), R, torch.tensor([[0.0, 0.0, 0.5]])).tolist()
        [True]
    """
    check_pose_pair(R_pred, t_pred, R_gt, t_gt)
    return (rotation_error(R_pred, R_gt, sym_R=sym_R) < deg) & (translation_error(t_pred, t_gt) < cm / 100.0)


def projection_error(R_pred: Tensor, t_pred: Tensor, R_gt: Tensor, t_gt: Tensor, points: Tensor, K: Tensor) -> Tensor:
    r"""2D projection error: mean pixel distance ``mean_x ‖π(K(R̂x + t̂)) − π(K(Rx + t))‖₂``.

    A sample with a model point at ``z ≤ 0`` in either pose (no valid projection) gives ``inf``.

    Args:
        R_pred, t_pred, R_gt, t_gt, points: as in :func:`add`.
        K: intrinsics (B, 3, 3).

    Returns:
        (B,) pixels.

    Example:
        >>> K = torch.tensor([[[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]])
        >>> R = torch.eye(3)[None]; pts = torch.zeros(1, 1, 3)
        >>> projection_error(R, torch.tensor([[0.01, 0.0, 1.0]]), R, torch.tensor([[0.0, 0.0, 1.0]]), pts, K)
        tensor([5.])
    """
    B = check_pose_pair(R_pred, t_pred, R_gt, t_gt, points)
    check_shape(K, "K", (B, 3, 3))
    uv_pred, ok_pred = project_points(transform_points(R_pred, t_pred, points), K)
    uv_gt, ok_gt = project_points(transform_points(R_gt, t_gt, points), K)
    dist = torch.linalg.vector_norm(uv_pred - uv_gt, dim=-1)
    return dist.masked_fill(~(ok_pred & ok_gt), math.inf).mean(-1)
