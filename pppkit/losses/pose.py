"""Pose losses: symmetry-aware point matching (L_R) and SITE centre/depth L1 (L_center, L_z)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from pppkit._checks import check_shape
from pppkit.geometry.points import transform_points

__all__ = ["PoseLoss", "center_depth_loss", "point_matching_loss"]

# Elements (B * chunk * P * 3) evaluated at once when searching the closest symmetric ground truth.
_CHUNK_ELEMENTS = 1 << 24


def _closest_by_rotation(R_pred: Tensor, R_gt: Tensor, sym_R: Tensor) -> Tensor:
    """Index (B,) of the symmetry with the smallest angle between R̂ and R S_m (max tr(R̂ᵀ R S_m))."""
    return (R_pred.unsqueeze(1) * (R_gt.unsqueeze(1) @ sym_R)).sum((-1, -2)).argmax(dim=1)


def _closest_by_loss(
    R_pred: Tensor, R_gt: Tensor, points: Tensor, sym_R: Tensor, dt: Tensor | None, sym_t: Tensor | None
) -> Tensor:
    """Index (B,) of the symmetry minimising mean ‖R̂x + t̂ − (R(S_m x + s_m) + t)‖₁ (dt = t̂ − t, or None)."""
    # ‖D x + d‖₁ with D = R̂ − R S_m: one (P, 3) x (3, 3m) product per sample, chunked over M.
    B, P = points.shape[:2]
    M = sym_R.shape[1]
    chunk = max(1, _CHUNK_ELEMENTS // max(1, B * P * 3))
    costs = []
    for start in range(0, M, chunk):
        R_s = R_gt.unsqueeze(1) @ sym_R[:, start : start + chunk]  # (B, m, 3, 3)
        m = R_s.shape[1]
        diff = points @ (R_pred.unsqueeze(1) - R_s).reshape(B, 3 * m, 3).transpose(1, 2)  # (B, P, 3m)
        if dt is not None:
            d = dt.unsqueeze(1).expand(-1, m, -1)
            if sym_t is not None:
                d = d - (R_gt.unsqueeze(1) @ sym_t[:, start : start + chunk, :, None])[..., 0]
            diff = diff + d.reshape(B, 1, 3 * m)
        costs.append(diff.abs_().sum(1).reshape(B, m, 3).sum(-1) / P)
    return torch.cat(costs, dim=1).argmin(dim=1)


def point_matching_loss(
    R_pred: Tensor,
    R_gt: Tensor,
    points: Tensor,
    sym_R: Tensor | None = None,
    *,
    extents: Tensor | None = None,
    t_pred: Tensor | None = None,
    t_gt: Tensor | None = None,
    sym_t: Tensor | None = None,
    closest: str = "loss",
) -> Tensor:
    r"""Symmetry-aware point-matching loss (PPP-Net / GDR-Net ``L_R``).

    .. math::
        L = \frac{1}{B}\sum_b \frac{1}{e_b}\min_{m}\frac{1}{P}\sum_x
            \|\hat R_b x - R_b S_{bm} x\|_1,\qquad e_b = \max(\text{extents}_b)

    with the symmetries ``S_bm`` of sample ``b``. The minimising ``m`` is found without gradient
    (all ``m`` at once, chunked over ``M`` to bound memory) and the loss is then evaluated with
    gradient for that symmetric ground truth only. With ``t_pred`` and ``t_gt`` the
    translation-inclusive variant compares ``R̂x + t̂`` with ``R (S x + s) + t``, ``s = sym_t``;
    without them ``sym_t`` is unused (the offset of a symmetry is a translation).

    Args:
        R_pred: predicted rotations (B, 3, 3).
        R_gt: ground-truth rotations (B, 3, 3).
        points: model points (B, P, 3), metres, model frame.
        sym_R: symmetry rotations (B, M, 3, 3), identity-padded (see :func:`pad_symmetries`);
            ``None`` for the plain (asymmetric) loss.
        extents: model box sizes (B, 3); ``None`` uses the points' bounding box.
        t_pred: predicted translations (B, 3) for the translation-inclusive variant.
        t_gt: ground-truth translations (B, 3), required with ``t_pred``.
        sym_t: symmetry translations (B, M, 3) (zeros when ``None``).
        closest: how the symmetric ground truth is chosen: ``"loss"`` (the paper's minimum of
            the loss itself, cost O(B·M·P)) or ``"rotation"`` (the smallest geodesic angle to
            ``R̂``, as in GDR-Net's code, cost O(B·M); translations are then not considered).

    Returns:
        scalar loss (dimensionless: distances over the max extent).

    Example:
        >>> R = torch.eye(3)[None]
        >>> pts = torch.tensor([[[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]]])
        >>> flip = torch.diag(torch.tensor([-1.0, -1.0, 1.0]))[None]   # 180 deg about z
        >>> float(point_matching_loss(flip, R, pts))                     # |0.2| + |0.0| over extent 0.2
        1.0
        >>> float(point_matching_loss(flip, R, pts, torch.stack([torch.eye(3), flip[0]])[None]))
        0.0
    """
    check_shape(R_pred, "R_pred", (None, 3, 3))
    B = R_pred.shape[0]
    check_shape(R_gt, "R_gt", (B, 3, 3))
    check_shape(points, "points", (B, None, 3))
    check_shape(sym_R, "sym_R", (B, None, 3, 3), optional=True)
    check_shape(extents, "extents", (B, 3), optional=True)
    if (t_pred is None) != (t_gt is None):
        raise ValueError("t_pred and t_gt must be given together (translation-inclusive variant)")
    check_shape(t_pred, "t_pred", (B, 3), optional=True)
    check_shape(t_gt, "t_gt", (B, 3), optional=True)
    if sym_t is not None:
        if sym_R is None:
            raise ValueError("sym_t given without sym_R")
        check_shape(sym_t, "sym_t", (B, sym_R.shape[1], 3), optional=True)
    with_t = t_pred is not None
    pred = transform_points(R_pred, t_pred, points)  # (B, P, 3)

    if closest not in ("loss", "rotation"):
        raise ValueError(f"closest must be 'loss' or 'rotation', got {closest!r}")
    if sym_R is None:
        gt = transform_points(R_gt, t_gt, points)
    else:
        # Closest symmetric ground truth per sample, chosen without gradient.
        with torch.no_grad():
            if closest == "rotation":
                best = _closest_by_rotation(R_pred, R_gt, sym_R)
            else:
                best = _closest_by_loss(R_pred, R_gt, points, sym_R, (t_pred - t_gt) if with_t else None, sym_t)
        idx = torch.arange(B, device=R_pred.device)
        S = sym_R[idx, best]
        R_best = R_gt @ S
        t_best = None
        if with_t:
            t_best = t_gt if sym_t is None else t_gt + (R_gt @ sym_t[idx, best, :, None])[..., 0]
        gt = transform_points(R_best, t_best, points)

    per_sample = (pred - gt).abs().sum(-1).mean(-1)  # (B,)
    if extents is None:
        extents = points.amax(dim=1) - points.amin(dim=1)
    scale = extents.amax(dim=-1).clamp_min(torch.finfo(extents.dtype).tiny)
    return (per_sample / scale).mean()


#: How :func:`center_depth_loss` measures the depth error (see its docstring).
DEPTH_ERRORS = ("absolute", "relative")


def _check_depth(depth: str) -> None:
    if depth not in DEPTH_ERRORS:
        raise ValueError(f"depth must be one of {DEPTH_ERRORS} (loss.pose.depth), got {depth!r}")


def center_depth_loss(site_pred: Tensor, site_gt: Tensor, depth: str = "absolute") -> tuple[Tensor, Tensor]:
    r"""SITE losses ``L_center = ‖(δx̂ − δx, δŷ − δy)‖₁`` and ``L_z``, batch means.

    ``depth="absolute"`` (the paper's) is ``L_z = |δẑ − δz|``. ``"relative"`` is
    ``L_z = |δẑ − δz| / δz``, which is the relative error of the decoded depth, ``|t̂_z − t_z| / t_z``,
    because :math:`t_z = r\,\delta_z` with the ROI's zoom ratio :math:`r`. The absolute form
    weighs every ROI's δz error alike, but a δz error becomes a depth error :math:`r` times as
    large. A thin object seen along its length has a small box and a large zoom ratio, so the
    absolute form under-weighs exactly the ROIs whose depth it gets most wrong.

    Args:
        site_pred: predicted SITE (B, 3) = (δx, δy, δz).
        site_gt: ground-truth SITE (B, 3); with ``depth="relative"`` every δz must be > 0.
        depth: ``"absolute"`` or ``"relative"`` (above).

    Returns:
        ``(L_center, L_z)`` scalars.

    Example:
        >>> c, z = center_depth_loss(torch.tensor([[0.1, -0.2, 3.0]]), torch.tensor([[0.0, 0.0, 2.5]]))
        >>> round(float(c), 6), round(float(z), 6)
        (0.3, 0.5)
        >>> _, z = center_depth_loss(torch.tensor([[0.1, -0.2, 3.0]]), torch.tensor([[0.0, 0.0, 2.5]]), "relative")
        >>> round(float(z), 6)
        0.2
    """
    check_shape(site_pred, "site_pred", (None, 3))
    check_shape(site_gt, "site_gt", (site_pred.shape[0], 3))
    _check_depth(depth)
    diff = (site_pred - site_gt).abs()
    z = diff[:, 2]
    if depth == "relative":
        # a check that reads the data: skipped while compiling (as the priors' are), where it would split the graph
        if not torch.compiler.is_compiling() and bool((site_gt[:, 2] <= 0).any()):
            raise ValueError(
                f"a relative depth loss needs every ground-truth δz > 0, got min {site_gt[:, 2].min().item():.4g}"
            )
        z = z / site_gt[:, 2]
    return diff[:, :2].sum(-1).mean(), z.mean()


class PoseLoss(nn.Module):
    r"""``L_pose = w_R L_R + w_center L_center + w_z L_z`` (PPP-Net Eq. 4).

    Args:
        w_rot: weight of the point-matching rotation loss ``L_R``.
        w_center: weight of the SITE centre loss.
        w_z: weight of the SITE depth loss.
        closest: symmetric ground-truth choice of :func:`point_matching_loss` (``"loss"`` or ``"rotation"``).
        depth: the depth error of ``L_z``, ``"absolute"`` (the paper's) or ``"relative"``
            (:func:`center_depth_loss`).

    Returns from ``forward``: ``(total scalar, {"rot", "center", "z"} scalars)``; the terms are
    unweighted, the total weighted.

    Example:
        >>> loss = PoseLoss()
        >>> R = torch.eye(3)[None]
        >>> site = torch.tensor([[0.0, 0.0, 2.0]])
        >>> total, terms = loss(R, R, site, site, torch.rand(1, 50, 3), torch.ones(1, 3))
        >>> float(total), sorted(terms)
        (0.0, ['center', 'rot', 'z'])
    """

    def __init__(
        self,
        w_rot: float = 1.0,
        w_center: float = 1.0,
        w_z: float = 1.0,
        closest: str = "loss",
        depth: str = "absolute",
    ) -> None:
        super().__init__()
        if closest not in ("loss", "rotation"):
            raise ValueError(f"closest must be 'loss' or 'rotation', got {closest!r}")
        _check_depth(depth)
        self.w_rot, self.w_center, self.w_z = float(w_rot), float(w_center), float(w_z)
        self.closest, self.depth = closest, depth

    def forward(
        self,
        R_pred: Tensor,
        R_gt: Tensor,
        site_pred: Tensor,
        site_gt: Tensor,
        points: Tensor,
        extents: Tensor,
        sym_R: Tensor | None = None,
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Compute the weighted pose loss (shapes as in :func:`point_matching_loss` and :func:`center_depth_loss`)."""
        rot = point_matching_loss(R_pred, R_gt, points, sym_R, extents=extents, closest=self.closest)
        center, z = center_depth_loss(site_pred, site_gt, self.depth)
        total = self.w_rot * rot + self.w_center * center + self.w_z * z
        return total, {"rot": rot, "center": center, "z": z}

    def extra_repr(self) -> str:
        return f"w_rot={self.w_rot}, w_center={self.w_center}, w_z={self.w_z}, closest={self.closest!r}, depth={self.depth!r}"
