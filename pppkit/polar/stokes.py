"""Linear Stokes vectors from polariser images, and DOLP / AOLP / unpolarised intensity.

Convention (the one place it lives): a polariser at angle ``a`` (radians, measured in the image
plane from image +x toward image +y, i.e. toward image *down*) transmits

    I(a) = ½ (S0 + S1·cos 2a + S2·sin 2a)

so ``S0`` is the total intensity and ``S0/2`` the unpolarised intensity (the mean of the 0/45/90/135
images). A sensor whose "45°" pixel points image up-right instead has the opposite handedness: pass
``angles=mirror_angles()`` wherever ``angles`` is accepted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import torch
from torch import Tensor

from pppkit._checks import check_floating, check_tensor

from ._math import safe_div, safe_sqrt

__all__ = [
    "DEFAULT_ANGLES",
    "aolp",
    "dolp",
    "intensities_from_stokes",
    "mirror_angles",
    "saturated_pixels",
    "stokes_from_intensities",
    "unpolarised_intensity",
]

DEFAULT_ANGLES: tuple[float, float, float, float] = (0.0, math.pi / 4, math.pi / 2, 3 * math.pi / 4)
"""Polariser angles (radians) of the quadruplet channels, in order 0°, 45°, 90°, 135°."""


def mirror_angles(angles: Sequence[float] = DEFAULT_ANGLES) -> tuple[float, ...]:
    """Polariser angles of a sensor with the opposite handedness (``a -> -a mod π``).

    Use it for a camera whose 45° pixel is oriented toward image up-right (the DEFAULT_ANGLES
    convention has it toward image down-right, since image y points down).

    Args:
        angles: polariser angles in radians, in channel order.

    Returns:
        the mirrored angles, same order.

    Example:
        >>> [round(math.degrees(a)) for a in mirror_angles()]
        [0, 135, 90, 45]
    """
    return tuple(float((-a) % math.pi) for a in angles)


def _angle_key(angles: Sequence[float]) -> tuple[float, ...]:
    if isinstance(angles, Tensor):
        angles = angles.detach().cpu().double().tolist()
    try:
        key = tuple(float(a) for a in angles)
    except TypeError as err:
        raise TypeError(f"angles must be a sequence of floats, got {type(angles).__name__}") from err
    if len(key) < 3:
        raise ValueError(f"angles needs at least 3 polariser angles, got {len(key)}")
    if not all(math.isfinite(a) for a in key):
        raise ValueError(f"angles must be finite, got {key}")
    return key


@lru_cache(maxsize=64)
def _design(key: tuple[float, ...]) -> tuple[Tensor, Tensor]:
    """Forward matrix A (N, 3) with I = A·S, and its pseudo-inverse (3, N), float64, built once."""
    a = torch.tensor(key, dtype=torch.float64)
    design = 0.5 * torch.stack([torch.ones_like(a), torch.cos(2 * a), torch.sin(2 * a)], dim=1)
    sv = torch.linalg.svdvals(design)
    if sv[-1] < 1e-6 * sv[0]:
        raise ValueError(f"angles {key} are degenerate: need at least 3 distinct polariser angles modulo π")
    return design, torch.linalg.pinv(design)


def _is_default(key: tuple[float, ...]) -> bool:
    return len(key) == 4 and all(abs(a - b) < 1e-12 for a, b in zip(key, DEFAULT_ANGLES))


def _check_stack(x: Tensor, n: int | None, name: str) -> None:
    check_floating(check_tensor(x, name), name)
    if x.ndim < 2 or (n is not None and x.shape[1] != n):
        want = f"{n}" if n is not None else "N"
        raise ValueError(f"{name} must be (B, {want}, ...) e.g. (B, {want}, C, H, W), got {tuple(x.shape)}")


def stokes_from_intensities(intensities: Tensor, angles: Sequence[float] = DEFAULT_ANGLES) -> Tensor:
    """Linear Stokes vector (S0, S1, S2) by least squares from images behind linear polarisers.

    The closed form ``S0 = ½ΣI, S1 = I0 − I90, S2 = I45 − I135`` is used for DEFAULT_ANGLES, the
    cached pseudo-inverse of the design matrix for any other set of >= 3 distinct angles.

    Args:
        intensities: (B, N, C, H, W) (or any (B, N, ...)) images, channel n behind ``angles[n]``.
        angles: N polariser angles in radians.

    Returns:
        (B, 3, C, H, W) Stokes vector (S0, S1, S2).

    Example:
        >>> quad = torch.tensor([1.0, 0.5, 0.0, 0.5]).view(1, 4, 1, 1, 1)
        >>> stokes_from_intensities(quad).flatten().tolist()
        [1.0, 1.0, 0.0]
    """
    key = _angle_key(angles)
    _check_stack(intensities, len(key), "intensities")
    if _is_default(key):
        i0, i45, i90, i135 = intensities.unbind(1)
        return torch.stack([0.5 * (i0 + i45 + i90 + i135), i0 - i90, i45 - i135], dim=1)
    pinv = _design(key)[1].to(device=intensities.device, dtype=intensities.dtype)
    return torch.einsum("kn,bn...->bk...", pinv, intensities)


def intensities_from_stokes(stokes: Tensor, angles: Sequence[float] = DEFAULT_ANGLES) -> Tensor:
    """Images behind linear polarisers from a linear Stokes vector: ``I(a) = ½(S0 + S1 cos2a + S2 sin2a)``.

    Args:
        stokes: (B, 3, C, H, W) (or any (B, 3, ...)) Stokes vector.
        angles: N polariser angles in radians.

    Returns:
        (B, N, C, H, W) intensities in the order of ``angles``.

    Example:
        >>> s = torch.tensor([1.0, 1.0, 0.0]).view(1, 3, 1, 1, 1)
        >>> intensities_from_stokes(s).flatten().tolist()
        [1.0, 0.5, 0.0, 0.5]
    """
    key = _angle_key(angles)
    _check_stack(stokes, 3, "stokes")
    design = _design(key)[0].to(device=stokes.device, dtype=stokes.dtype)
    return torch.einsum("nk,bk...->bn...", design, stokes)


def dolp(stokes: Tensor) -> Tensor:
    """Degree of linear polarisation ``hypot(S1, S2) / S0``, clipped to [0, 1].

    ``S0 <= 0`` (no light, or noise below zero) gives 0; NaN propagates. Gradients stay finite at
    ``S1 = S2 = 0`` and ``S0 = 0``.

    Args:
        stokes: (B, 3, ...) Stokes vector.

    Returns:
        (B, ...) DOLP, e.g. (B, C, H, W) for (B, 3, C, H, W) input.

    Example:
        >>> dolp(torch.tensor([[2.0, 0.6, 0.8]])).tolist()
        [0.5]
    """
    _check_stack(stokes, 3, "stokes")
    s0, s1, s2 = stokes.unbind(1)
    rho = safe_div(safe_sqrt(s1 * s1 + s2 * s2), torch.where(s0 <= 0, 0.0, s0))
    return rho.clamp(max=1.0)


def aolp(stokes: Tensor) -> Tensor:
    """Angle of linear polarisation ``½·atan2(S2, S1)`` in [0, π) (same angle convention as the polarisers).

    Unpolarised light (``S1 = S2 = 0``) gives 0 with a zero gradient; NaN propagates.

    Args:
        stokes: (B, 3, ...) Stokes vector.

    Returns:
        (B, ...) AOLP in radians.

    Example:
        >>> round(aolp(torch.tensor([[1.0, 0.0, -0.5]])).item(), 4)  # -45° -> 135°
        2.3562
    """
    _check_stack(stokes, 3, "stokes")
    _, s1, s2 = stokes.unbind(1)
    phi = _half_atan2(s2, s1)
    phi = torch.where(phi < 0, phi + math.pi, phi)
    return torch.where(phi >= math.pi, phi - math.pi, phi)  # float rounding of -tiny + π


def _half_atan2(y: Tensor, x: Tensor) -> Tensor:
    """``½·atan2(y, x)`` with 0 and a zero gradient at the origin."""
    zero = (x == 0) & (y == 0)
    return 0.5 * torch.atan2(torch.where(zero, 0.0, y), torch.where(zero, 1.0, x))


def unpolarised_intensity(stokes: Tensor) -> Tensor:
    """Unpolarised intensity ``S0 / 2`` (the mean of the 0/45/90/135 images).

    Args:
        stokes: (B, 3, ...) Stokes vector.

    Returns:
        (B, ...) intensity.

    Example:
        >>> unpolarised_intensity(torch.tensor([[2.0, 0.5, 0.1]])).tolist()
        [1.0]
    """
    _check_stack(stokes, 3, "stokes")
    return 0.5 * stokes[:, 0]


def saturated_pixels(intensities: Tensor, full_scale: float = 1.0) -> Tensor:
    """Pixels where any polariser image of any channel reached the sensor's full scale.

    A clipped image breaks the sinusoid ``I(a)`` the Stokes vector is fitted to, so DOLP and AOLP
    are wrong there (clipping lowers the brightest image: the DOLP comes out too low); leave these
    pixels out of anything that reads the polarisation quantitatively, e.g. the ``mask`` of
    :func:`~pppkit.polar.estimate_refractive_index`.

    Args:
        intensities: (B, N, C, H, W) polariser images (the quadruplet), in units of ``full_scale``.
        full_scale: the value a saturated sample has (1 for images normalised to [0, 1]).

    Returns:
        (B, 1, H, W) bool.

    Example:
        >>> quad = torch.tensor([1.0, 0.5, 0.2, 0.5]).view(1, 4, 1, 1, 1).expand(1, 4, 3, 1, 2)
        >>> saturated_pixels(quad).shape, bool(saturated_pixels(quad).all())
        (torch.Size([1, 1, 1, 2]), True)
    """
    _check_stack(intensities, None, "intensities")
    if intensities.ndim != 5:
        raise ValueError(f"intensities must be (B, N, C, H, W), got {tuple(intensities.shape)}")
    return (intensities.detach() >= full_scale).any(dim=1).any(dim=1, keepdim=True)
