"""Classical robust PnP over OpenCV (``solvePnPRansac``), sparse and dense (NOCS + mask on an ROI grid)."""

from __future__ import annotations

import time
from typing import Any

import cv2
import numpy as np
import torch
from torch import Tensor

from pppkit._checks import check_batch, check_floating, check_shape
from pppkit.pnp.dense import coverage_weights, dense_correspondences
from pppkit.pnp.result import PoseResult

__all__ = ["ransac_pnp", "dense_ransac_pnp", "PNP_METHODS", "USAC_METHODS"]

#: PnP solvers usable for the minimal samples / refit (OpenCV 5 has no DLS / UPnP).
PNP_METHODS: dict[str, int] = {
    "iterative": cv2.SOLVEPNP_ITERATIVE,
    "epnp": cv2.SOLVEPNP_EPNP,
    "sqpnp": cv2.SOLVEPNP_SQPNP,
}
#: OpenCV USAC variants (robust estimation framework with local optimisation).
USAC_METHODS: dict[str, int] = {
    "default": cv2.USAC_DEFAULT,
    "parallel": cv2.USAC_PARALLEL,
    "fast": cv2.USAC_FAST,
    "accurate": cv2.USAC_ACCURATE,
    "prosac": cv2.USAC_PROSAC,
    "magsac": cv2.USAC_MAGSAC,
}
_MIN_POINTS = 4


def _solve_one(
    obj: np.ndarray,
    img: np.ndarray,
    K: np.ndarray,
    threshold: float,
    iterations: int,
    confidence: float,
    flags: int,
    usac_flags: int | None,
    refine_lm: bool,
) -> tuple[np.ndarray, np.ndarray, int, float] | None:
    """Solve one ROI; ``None`` on any failure (too few points, OpenCV error, non-finite or behind camera)."""
    if obj.shape[0] < _MIN_POINTS:
        return None
    try:
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            obj,
            img,
            K,
            None,
            iterationsCount=iterations,
            reprojectionError=threshold,
            confidence=confidence,
            flags=flags if usac_flags is None else usac_flags,
        )
        if not ok or inliers is None or len(inliers) < _MIN_POINTS:
            return None
        idx = inliers[:, 0]
        if usac_flags is not None:  # USAC refits with its own solver: refit on its inliers with `method`
            ok, rvec, tvec = cv2.solvePnP(obj[idx], img[idx], K, None, rvec, tvec, True, flags)
            if not ok:
                return None
        if refine_lm:
            rvec, tvec = cv2.solvePnPRefineLM(obj[idx], img[idx], K, None, rvec, tvec)
        R, _ = cv2.Rodrigues(rvec)
    except cv2.error:
        return None
    t = tvec.reshape(3)
    if not (np.isfinite(R).all() and np.isfinite(t).all()) or t[2] <= 0:
        return None
    hom = (obj[idx] @ R.T + t) @ K.T
    diff = hom[:, :2] / hom[:, 2:] - img[idx]
    residual = float(np.sqrt(np.einsum("ij,ij->i", diff, diff)).mean())
    return R, t, len(idx), residual


def ransac_pnp(
    points_3d: Tensor,
    points_2d: Tensor,
    K: Tensor,
    valid: Tensor | None = None,
    *,
    reproj_threshold: float = 2.0,
    iterations: int = 200,
    confidence: float = 0.99,
    method: str = "epnp",
    refine_lm: bool = True,
    usac: str | None = None,
    seed: int | None = 0,
) -> PoseResult:
    """Robust PnP per ROI with OpenCV's ``solvePnPRansac`` (not differentiable).

    OpenCV samples minimal sets with EPnP (P3P when exactly 4 points are given) and refits on the
    inliers with ``method``; ``refine_lm`` then runs ``solvePnPRefineLM`` on the inliers. With ``usac``
    OpenCV's USAC framework replaces classic RANSAC and ``method`` refits on its inliers. An ROI with
    fewer than 4 valid points, an OpenCV failure or error, a non-finite pose or one behind the camera
    (:math:`t_z \\le 0`) is returned as failed (NaN pose) — this function does not raise on data.

    Args:
        points_3d: model points of shape :math:`(B, N, 3)` (metres).
        points_2d: their pixels of shape :math:`(B, N, 2)` (OpenCV pixel-centre convention).
        K: intrinsics of shape :math:`(B, 3, 3)` (no distortion).
        valid: which correspondences to use, :math:`(B, N)` bool; all when ``None``.
        reproj_threshold: inlier threshold (pixels).
        iterations: maximal RANSAC iterations.
        confidence: RANSAC confidence.
        method: ``"epnp"``, ``"iterative"`` or ``"sqpnp"`` (see :data:`PNP_METHODS`).
        refine_lm: refine on the inliers with Levenberg–Marquardt.
        usac: ``None`` or a key of :data:`USAC_METHODS` (``"magsac"``, ``"accurate"``, ...).
        seed: seeds OpenCV's RNG before each ROI for reproducible results (``None``: leave it alone).

    Returns:
        :class:`PoseResult` on the device / dtype of ``points_3d``; ``residual`` is the mean inlier
        reprojection error.

    Example:
        >>> import kornia
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
        >>> X = torch.rand(1, 50, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 0.5
        >>> t = torch.tensor([[0.1, 0.0, 2.0]], dtype=torch.float64)
        >>> x = kornia.geometry.camera.project_points(X + t[:, None], K[:, None])
        >>> res = ransac_pnp(X, x, K)
        >>> bool(res.success), torch.allclose(res.t, t), torch.allclose(res.R, torch.eye(3, dtype=torch.float64))
        (True, True, True)
    """
    check_floating(check_shape(points_3d, "points_3d", ("B", "N", 3)), "points_3d")
    check_shape(points_2d, "points_2d", (points_3d.shape[0], points_3d.shape[1], 2))
    check_shape(K, "K", ("B", 3, 3))
    batch = check_batch({"points_3d": points_3d, "K": K})
    if valid is not None:
        check_shape(valid, "valid", tuple(points_3d.shape[:2]))
        if valid.dtype != torch.bool:
            raise TypeError(f"valid must be a bool tensor, got {valid.dtype}")
    if method not in PNP_METHODS:
        raise ValueError(f"method must be one of {sorted(PNP_METHODS)}, got {method!r}")
    if usac is not None and usac not in USAC_METHODS:
        raise ValueError(f"usac must be None or one of {sorted(USAC_METHODS)}, got {usac!r}")
    if reproj_threshold <= 0 or iterations <= 0 or not 0 < confidence < 1:
        raise ValueError(
            "need reproj_threshold > 0, iterations > 0 and 0 < confidence < 1, got "
            f"{reproj_threshold}, {iterations}, {confidence}"
        )
    obj_all = points_3d.detach().to("cpu", torch.float64).contiguous().numpy()
    img_all = points_2d.detach().to("cpu", torch.float64).contiguous().numpy()
    K_all = K.detach().cpu().double().numpy()
    keep = None if valid is None else valid.detach().cpu().numpy()
    result = PoseResult.failed(batch, dtype=torch.float64)
    usac_flags = None if usac is None else USAC_METHODS[usac]
    for b in range(batch):
        start = time.perf_counter()
        obj, img = obj_all[b], img_all[b]
        if keep is not None:
            obj, img = obj[keep[b]], img[keep[b]]
        if seed is not None:
            cv2.setRNGSeed(seed)
        solved = _solve_one(
            obj,
            img,
            K_all[b],
            reproj_threshold,
            iterations,
            confidence,
            PNP_METHODS[method],
            usac_flags,
            refine_lm,
        )
        if solved is not None:
            R, t, count, residual = solved
            result.R[b] = torch.from_numpy(R)
            result.t[b] = torch.from_numpy(t)
            result.success[b] = True
            result.inliers[b] = count
            result.residual[b] = residual
        result.time_ms[b] = 1e3 * (time.perf_counter() - start)
    return PoseResult(
        R=result.R.to(points_3d),
        t=result.t.to(points_3d),
        success=result.success.to(points_3d.device),
        inliers=result.inliers.to(points_3d.device),
        residual=result.residual.to(points_3d),
        time_ms=result.time_ms.to(points_3d),
    )


def dense_ransac_pnp(
    nocs: Tensor,
    mask: Tensor,
    extents: Tensor,
    K: Tensor,
    roi_center: Tensor,
    roi_size: Tensor,
    *,
    mask_threshold: float = 0.5,
    **ransac_kwargs: Any,
) -> PoseResult:
    """RANSAC-PnP from dense NOCS predicted on an ROI grid, posed in the ORIGINAL camera ``K``.

    Every ROI cell with ``mask > mask_threshold`` gives one correspondence (a mask head trained on
    coverage targets predicts each cell's covered fraction, so the threshold is the least predicted
    coverage a cell needs; lower it to keep thin parts): the model point
    :math:`(\\mathrm{nocs} - 0.5)\\cdot e` and the image point of the ROI pixel centre mapped back into the
    full image (:func:`~pppkit.geometry.roi_pixel_grid`), so no ROI intrinsics are needed.

    Args:
        nocs: NOCS maps of shape :math:`(B, 3, s, s)` in [0, 1].
        mask: mask probabilities (predicted coverage) or {0, 1} of shape :math:`(B, 1, s, s)`.
        extents: object extents of shape :math:`(B, 3)` (metres).
        K: full-image intrinsics of shape :math:`(B, 3, 3)`.
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        mask_threshold: cells with ``mask`` above it are used, in ``[0, 1)``.
        **ransac_kwargs: keyword arguments of :func:`ransac_pnp`.

    Returns:
        :class:`PoseResult` (see :func:`ransac_pnp`).

    Example:
        >>> from pppkit.geometry import render_box_nocs
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
        >>> R = torch.tensor([[[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0], [0.48, 0.64, 0.6]]], dtype=torch.float64)
        >>> t = torch.tensor([[0.05, 0.02, 0.8]], dtype=torch.float64)
        >>> extents = torch.tensor([[0.2, 0.15, 0.1]], dtype=torch.float64)
        >>> center = torch.tensor([[351.0, 252.0]], dtype=torch.float64)
        >>> size = torch.tensor([220.0], dtype=torch.float64)
        >>> nocs, mask = render_box_nocs(R, t, extents, K, center, size, 64)
        >>> res = dense_ransac_pnp(nocs, mask, extents, K, center, size)
        >>> bool(res.success), torch.allclose(res.t, t, atol=1e-6)
        (True, True)
    """
    points_3d, points_2d = dense_correspondences(nocs, extents, roi_center, roi_size)
    size = nocs.shape[-1]
    check_shape(mask, "mask", (nocs.shape[0], 1, size, size))
    check_batch({"nocs": nocs, "K": K})
    valid = coverage_weights(mask, mask_threshold, "mask_threshold (pnp.ransac.mask_threshold)") > 0
    return ransac_pnp(points_3d, points_2d, K, valid, **ransac_kwargs)
