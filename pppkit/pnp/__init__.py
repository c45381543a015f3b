"""pppkit.pnp: pose from dense correspondences — the learned Patch-PnP head and classical solvers.

All solvers return a :class:`PoseResult`; failures are flagged and carry NaN poses.

- :class:`PatchPnP`: learned head (GDR-Net), differentiable, allocentric 6D rotation + SITE;
- :func:`ransac_pnp` / :func:`dense_ransac_pnp`: OpenCV RANSAC / USAC, robust, not differentiable;
- :func:`dlt_pnp` (+ :func:`gauss_newton_refine`): kornia's weighted DLT, differentiable, not robust.
"""

from pppkit.pnp.dlt import dlt_pnp, gauss_newton_refine, reprojection_errors
from pppkit.pnp.patch_pnp import PATCH_COORDINATES, PatchPnP, PatchPnPOutput
from pppkit.pnp.ransac import PNP_METHODS, USAC_METHODS, dense_ransac_pnp, ransac_pnp
from pppkit.pnp.result import PoseResult

__all__ = [
    "PATCH_COORDINATES",
    "PNP_METHODS",
    "USAC_METHODS",
    "PatchPnP",
    "PatchPnPOutput",
    "PoseResult",
    "dense_ransac_pnp",
    "dlt_pnp",
    "gauss_newton_refine",
    "ransac_pnp",
    "reprojection_errors",
]
