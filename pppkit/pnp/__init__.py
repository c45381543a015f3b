"""pppkit.pnp: pose from dense correspondences — the learned Patch-PnP head and classical solvers.

All solvers return a :class:`PoseResult`; failures are flagged and carry NaN poses.

- :class:`PatchPnP`: learned head (GDR-Net), differentiable, allocentric 6D rotation + SITE;
- :func:`ransac_pnp` / :func:`dense_ransac_pnp`: OpenCV RANSAC / USAC, robust, not differentiable;
- :func:`dlt_pnp` (+ :func:`gauss_newton_refine`): kornia's weighted DLT, differentiable, not robust;
- :func:`fit_translation` / :func:`dense_fit_translation`: the translation with the rotation held
  fixed, differentiable; the hybrid solver (a learned rotation, the translation from the NOCS).
"""

from pppkit.pnp.dense import coverage_weights, dense_correspondences
from pppkit.pnp.dlt import dlt_pnp, gauss_newton_refine, pixel_jacobian, reprojection_errors
from pppkit.pnp.patch_pnp import PATCH_COORDINATES, PatchPnP, PatchPnPOutput
from pppkit.pnp.ransac import PNP_METHODS, USAC_METHODS, dense_ransac_pnp, ransac_pnp
from pppkit.pnp.result import PoseResult
from pppkit.pnp.translation import dense_fit_translation, fit_translation

__all__ = [
    "PATCH_COORDINATES",
    "PNP_METHODS",
    "USAC_METHODS",
    "PatchPnP",
    "PatchPnPOutput",
    "PoseResult",
    "coverage_weights",
    "dense_correspondences",
    "dense_fit_translation",
    "dense_ransac_pnp",
    "dlt_pnp",
    "fit_translation",
    "gauss_newton_refine",
    "pixel_jacobian",
    "ransac_pnp",
    "reprojection_errors",
]
