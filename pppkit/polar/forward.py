"""Forward model: normals + material + radiance -> Stokes vector / polarisation quadruplet.

Diffuse light leaves with AOLP = azimuth α and DOLP ρ_d(θ); specular light with AOLP = α − π/2 and
DOLP ρ_s(θ); the Stokes vectors of the two parts add. θ and α are those of the normal in each
pixel's ray frame (see normals.rotate_to_optical_axis), the exact inverse of physical_normals.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from pppkit._checks import check_floating, check_shape

from ._math import as_eta, safe_div, safe_sqrt, tracks_grad
from .fresnel import _dolp_diffuse_sc, _dolp_specular_sc
from .normals import _check_dirs, _rotate_components
from .stokes import DEFAULT_ANGLES, intensities_from_stokes

__all__ = ["polarisation_stokes", "render_polarisation"]


def _check_image(x: Tensor, b: int, h: int, w: int, name: str, channels: int | None = None) -> None:
    """``x`` must be a floating-point ``(b, channels, h, w)`` map (any channel count when None)."""
    check_floating(check_shape(x, name, (b, "C" if channels is None else channels, h, w)), name)


def _ray_frame_angles(normals: Tensor, view_dirs: Tensor | None) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """``(cos θ, sin²θ, cos 2α, sin 2α)``, each (B, 1, H, W), of (B, 3, H, W) normals in each pixel's ray frame.

    Normals are normalised; back-facing ones count as grazing (cos θ = 0); zero normals give
    θ = 90°, α = 0 (shapes checked by the callers).
    """
    if view_dirs is None:
        nx, ny, nz = normals[:, 0:1], normals[:, 1:2], normals[:, 2:3]  # (B, 1, H, W) like eta maps
    else:
        nx, ny, nz = (x.unsqueeze(1) for x in _rotate_components(view_dirs, normals, inverse=True))
    hxy2 = nx * nx + ny * ny
    norm = safe_sqrt(hxy2 + nz * nz)
    c = torch.clamp(safe_div(-nz, norm), 0.0, 1.0)
    cos2a = safe_div(nx * nx - ny * ny, hxy2)
    sin2a = safe_div(2.0 * nx * ny, hxy2)
    return c, 1.0 - c * c, cos2a, sin2a


def polarisation_stokes(
    normals: Tensor,
    view_dirs: Tensor | None,
    eta: float | Tensor,
    diffuse: Tensor,
    specular: Tensor,
    *,
    specular_dolp: Tensor | None = None,
    diffuse_dolp: Tensor | None = None,
) -> Tensor:
    """Linear Stokes vector of a surface reflecting diffuse and specular light.

    ``S0 = D + S``, ``(S1, S2) = (D ρ_d − S ρ_s) (cos 2α, sin 2α)``. Normals are normalised;
    normals facing away from the camera are treated as grazing (θ = 90°); zero normals
    (background) give θ = 90° and α = 0, so give them zero radiance.

    Args:
        normals: (B, 3, H, W) camera-frame surface normals.
        view_dirs: (B, 3, H, W) unit viewing rays, or None for an orthographic view.
        eta: refractive index > 1: float, (B,) or a (B, 1, H, W) map (scenes mix materials).
        diffuse: (B, C, H, W) unpolarised radiance (S0) of the diffuse part.
        specular: (B, C, H, W) unpolarised radiance (S0) of the specular part.
        specular_dolp: (B, 1, H, W) DOLP of the specular part instead of the Fresnel one
            (e.g. dolp_specular_complex for metals).
        diffuse_dolp: (B, 1, H, W) DOLP of the diffuse part instead of the Fresnel one.

    Returns:
        (B, 3, C, H, W) Stokes vector.

    Example:
        >>> n = torch.tensor([0.5, 0.0, -0.75 ** 0.5]).view(1, 3, 1, 1)
        >>> s = polarisation_stokes(n, None, 1.5, torch.ones(1, 1, 1, 1), torch.zeros(1, 1, 1, 1))
        >>> from pppkit.polar import aolp, dolp, dolp_diffuse
        >>> round(float(dolp(s)), 6) == round(float(dolp_diffuse(torch.tensor(torch.pi / 6), 1.5)), 6)
        True
    """
    if not isinstance(normals, Tensor) or not normals.is_floating_point():
        raise TypeError("normals must be a floating-point Tensor")
    if normals.ndim != 4 or normals.shape[1] != 3:
        raise ValueError(f"normals must be (B, 3, H, W), got {tuple(normals.shape)}")
    b, _, h, w = normals.shape
    _check_image(diffuse, b, h, w, "diffuse")
    _check_image(specular, b, h, w, "specular", channels=diffuse.shape[1])
    if view_dirs is not None:
        _check_dirs(view_dirs, tuple(normals.shape))
    c, s2, cos2a, sin2a = _ray_frame_angles(normals, view_dirs)
    eta_map = as_eta(eta, c)
    if diffuse_dolp is None:
        rho_d = _dolp_diffuse_sc(s2, c, eta_map)
    else:
        _check_image(diffuse_dolp, b, h, w, "diffuse_dolp", channels=1)
        rho_d = diffuse_dolp
    if specular_dolp is None:
        rho_s = _dolp_specular_sc(s2, c, eta_map)
    else:
        _check_image(specular_dolp, b, h, w, "specular_dolp", channels=1)
        rho_s = specular_dolp
    # specular AOLP is α − π/2, i.e. (cos 2φ, sin 2φ) = −(cos 2α, sin 2α)
    amp = diffuse * rho_d - specular * rho_s
    if tracks_grad(diffuse, specular, amp, cos2a, sin2a):
        return torch.stack([diffuse + specular, amp * cos2a, amp * sin2a], dim=1)
    # no autograd: write the three components in place instead of stacking copies
    out = amp.new_empty((b, 3, *amp.shape[1:]))
    torch.add(diffuse, specular, out=out[:, 0])
    torch.mul(amp, cos2a, out=out[:, 1])
    torch.mul(amp, sin2a, out=out[:, 2])
    return out


def render_polarisation(
    normals: Tensor,
    view_dirs: Tensor | None,
    eta: float | Tensor,
    diffuse: Tensor,
    specular: Tensor,
    *,
    specular_dolp: Tensor | None = None,
    diffuse_dolp: Tensor | None = None,
    angles: Sequence[float] = DEFAULT_ANGLES,
) -> Tensor:
    """Polarisation quadruplet of a surface: polarisation_stokes followed by intensities_from_stokes.

    Args:
        normals, view_dirs, eta, diffuse, specular, specular_dolp, diffuse_dolp: as polarisation_stokes.
        angles: polariser angles of the output channels (radians).

    Returns:
        (B, N, C, H, W) images behind the polarisers (N = 4 for DEFAULT_ANGLES).

    Example:
        >>> n = torch.tensor([0.0, 0.0, -1.0]).view(1, 3, 1, 1)
        >>> q = render_polarisation(n, None, 1.5, torch.ones(1, 3, 1, 1), torch.zeros(1, 3, 1, 1))
        >>> q.shape, q.flatten().unique().tolist()
        (torch.Size([1, 4, 3, 1, 1]), [0.5])
    """
    stokes = polarisation_stokes(
        normals, view_dirs, eta, diffuse, specular, specular_dolp=specular_dolp, diffuse_dolp=diffuse_dolp
    )
    return intensities_from_stokes(stokes, angles)
