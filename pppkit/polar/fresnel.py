"""Fresnel DOLP models of the paper (Eq. 3, after Atkinson & Hancock 2006) and their inverses.

With ``s² = sin²θ``, ``c = cosθ`` and ``q = sqrt(η² − s²)`` the paper's Eq. 3 simplifies to

    ρ_d = k s² / (2 (q + c)² − k s²),   k = (η − 1/η)²          (diffuse)
    ρ_s = 2 w / (1 + w²),               w = q c / s²             (specular)

which gives closed-form inverses: diffuse is the "+" root of a quadratic in ``sin²θ``; specular
is ``w = (1 ± sqrt(1 − ρ²)) / ρ`` (one value per side of Brewster's angle ``atan η``) followed by
the root of a quadratic in ``sin²θ``. Both are written in cancellation-free forms.
"""

from __future__ import annotations

import numbers

import torch
from torch import Tensor

from pppkit._checks import check_floating, check_tensor

from ._math import as_eta, safe_div, safe_sqrt

__all__ = [
    "brewster_angle",
    "dolp_diffuse",
    "dolp_diffuse_max",
    "dolp_specular",
    "dolp_specular_complex",
    "dolp_transmitted",
    "zenith_from_dolp_diffuse",
    "zenith_from_dolp_specular",
    "zenith_from_dolp_transmitted",
]


def _check_float(x: Tensor, name: str) -> None:
    check_floating(check_tensor(x, name), name)


def _dolp_diffuse_sc(s2: Tensor, c: Tensor, eta: float | Tensor) -> Tensor:
    """Diffuse DOLP from sin²θ and cosθ (eta already broadcast)."""
    k = (eta - 1.0 / eta) ** 2
    q = torch.sqrt(eta * eta - s2)
    ks2 = k * s2
    return ks2 / (2.0 * (q + c) ** 2 - ks2)


def _dolp_specular_sc(s2: Tensor, c: Tensor, eta: float | Tensor) -> Tensor:
    """Specular DOLP from sin²θ and cosθ (eta already broadcast)."""
    q = torch.sqrt(eta * eta - s2)
    qc = q * c
    return 2.0 * s2 * qc / (qc * qc + s2 * s2)


def _dolp_transmitted_sc(s2: Tensor, c: Tensor, eta: float | Tensor, interfaces: int) -> Tensor:
    """DOLP after ``interfaces`` equal-angle transmissions from sin²θ and cosθ (eta already broadcast).

    One transmission leaves ``T_p / T_s = (1 + ρ_d) / (1 − ρ_d)``; the ratios multiply, so
    ``ρ_k = tanh(k atanh ρ_d)``.
    """
    return torch.tanh(interfaces * torch.atanh(_dolp_diffuse_sc(s2, c, eta)))


def _reflectance_sc(s2: Tensor, c: Tensor, eta: float | Tensor) -> Tensor:
    """Unpolarised Fresnel power reflectance ``(R_s + R_p) / 2`` from sin²θ and cosθ (real ``eta``)."""
    q = torch.sqrt(eta * eta - s2)  # η cos θ_t
    e2c = eta * eta * c
    return 0.5 * (((c - q) / (c + q)) ** 2 + ((e2c - q) / (e2c + q)) ** 2)


def dolp_diffuse(zenith: Tensor, eta: float | Tensor) -> Tensor:
    """DOLP of diffuse reflection at zenith (viewing) angle θ, paper Eq. 3 (top).

    Args:
        zenith: (B, ...) angle θ in [0, π/2] radians between the normal and the viewing ray.
        eta: refractive index > 1: float, (B,) or a tensor broadcastable to ``zenith``.

    Returns:
        (B, ...) DOLP in [0, (η²−1)/(η²+1)].

    Example:
        >>> round(dolp_diffuse(torch.tensor(torch.pi / 2), 1.5).item(), 4)
        0.3846
    """
    _check_float(zenith, "zenith")
    eta = as_eta(eta, zenith)
    s = torch.sin(zenith)
    return _dolp_diffuse_sc(s * s, torch.cos(zenith), eta)


def dolp_specular(zenith: Tensor, eta: float | Tensor) -> Tensor:
    """DOLP of specular reflection at zenith angle θ, paper Eq. 3 (bottom); 1 at Brewster's angle.

    Args:
        zenith: (B, ...) angle θ in [0, π/2] radians.
        eta: refractive index > 1: float, (B,) or a tensor broadcastable to ``zenith``.

    Returns:
        (B, ...) DOLP in [0, 1].

    Example:
        >>> round(dolp_specular(brewster_angle(torch.tensor(1.5)), 1.5).item(), 6)
        1.0
    """
    _check_float(zenith, "zenith")
    eta = as_eta(eta, zenith)
    s = torch.sin(zenith)
    return _dolp_specular_sc(s * s, torch.cos(zenith), eta)


def dolp_transmitted(zenith: Tensor, eta: float | Tensor, interfaces: int = 2) -> Tensor:
    """DOLP of light transmitted through ``interfaces`` surfaces, each crossed at the zenith θ.

    Unpolarised light crossing one interface leaves it polarised in the plane of incidence with
    ``(T_p − T_s) / (T_p + T_s)``, which is the diffuse DOLP (``interfaces=1`` is dolp_diffuse).
    Each further crossing multiplies the ratio ``T_p / T_s`` again (planes of incidence aligned), so
    ``ρ_k = tanh(k atanh ρ_d)``. A straight ray through a sphere, a cylinder or a thin parallel
    wall meets entry and exit surfaces at the same angle, so a solid glass body of revolution seen
    across its axis has 2 interfaces and a thin-walled hollow vessel (a bottle) 4.

    Args:
        zenith: (B, ...) angle θ in [0, π/2] radians between the front normal and the viewing ray.
        eta: refractive index > 1: float, (B,) or a tensor broadcastable to ``zenith``.
        interfaces: number of surfaces the light crosses (>= 1).

    Returns:
        (B, ...) DOLP in [0, 1).

    Example:
        >>> z = torch.tensor(1.2, dtype=torch.float64)
        >>> bool(torch.isclose(dolp_transmitted(z, 1.5, 1), dolp_diffuse(z, 1.5)))
        True
        >>> round(dolp_transmitted(torch.tensor(torch.pi / 2), 1.5, 4).item(), 4)
        0.9249
    """
    _check_float(zenith, "zenith")
    eta = as_eta(eta, zenith)
    s = torch.sin(zenith)
    return _dolp_transmitted_sc(s * s, torch.cos(zenith), eta, _check_interfaces(interfaces))


def _check_interfaces(interfaces: int) -> int:
    if isinstance(interfaces, bool) or not isinstance(interfaces, numbers.Integral) or interfaces < 1:
        raise ValueError(f"interfaces must be an int >= 1, got {interfaces!r}")
    return int(interfaces)


def dolp_diffuse_max(eta: float | Tensor) -> float | Tensor:
    """Largest diffuse DOLP, reached at θ = 90°: ``(η² − 1) / (η² + 1)``.

    Example:
        >>> round(dolp_diffuse_max(1.5), 4)
        0.3846
    """
    return (eta * eta - 1.0) / (eta * eta + 1.0)


def brewster_angle(eta: float | Tensor) -> Tensor:
    """Brewster's angle ``atan η`` (radians), where the specular DOLP is 1.

    Example:
        >>> round(float(brewster_angle(torch.tensor(1.5))), 4)
        0.9828
    """
    return torch.atan(torch.as_tensor(eta))


def _diffuse_sincos(rho: Tensor, eta: float | Tensor) -> tuple[Tensor, Tensor]:
    """(sinθ, cosθ) of the diffuse zenith for DOLP ``rho`` (eta already broadcast).

    With ``p² = 2ρ / (k (1 + ρ))`` (p = sinθ / (q + c)) and ``m = η² − 1``:
    ``sin²θ = p² (η² + 1 + 2r) / (1 + 4p²)`` with ``r = sqrt(η² − m² p²)``, and, free of
    cancellation near 90°, ``cosθ = (1 − m p²) / sqrt(1 + (3 − η²) p² + 2 p² r)``.
    """
    eta2 = eta * eta
    m, a = eta2 - 1.0, eta2 + 1.0
    rho_max = m / a
    rho = rho.clamp(0.0, rho_max) if isinstance(rho_max, float) else torch.minimum(rho.clamp(min=0.0), rho_max)
    k = m * m / eta2  # (η − 1/η)²
    p2 = 2.0 * rho / (k * (1.0 + rho))
    r = torch.sqrt(eta2 - m * m * p2)  # >= 1 for rho <= rho_max
    sin = safe_sqrt(p2 * (a + 2.0 * r) / (1.0 + 4.0 * p2))
    cos = (m - rho * a) / (m * (1.0 + rho)) * torch.rsqrt(1.0 + (3.0 - eta2) * p2 + 2.0 * p2 * r)
    return sin, cos


def _specular_sincos(rho: Tensor, eta: float | Tensor) -> tuple[tuple[Tensor, Tensor], tuple[Tensor, Tensor]]:
    """((sin, cos) below Brewster, (sin, cos) above Brewster) for specular DOLP ``rho``.

    ``t = ρ / (1 + sqrt(1 − ρ²))`` is w above Brewster and 1/w below (w = q c / s²). With
    ``m = η² − 1``, ``a = η² + 1``: above, ``R = sqrt(m² + 4η²t²)``, ``sin²θ = 2η² / (a + R)``,
    ``cosθ = 2ηt / sqrt((R + m)(a + R))``; below, ``R = sqrt(m²t² + 4η²)``,
    ``sin²θ = 2η²t / (ta + R)``, ``cosθ = 2η / sqrt((R + mt)(ta + R))`` (no cancellation).
    """
    eta2 = eta * eta
    m, a = eta2 - 1.0, eta2 + 1.0
    rho = torch.clamp(rho, 0.0, 1.0)
    t = rho / (1.0 + safe_sqrt(1.0 - rho * rho))
    r_above = torch.sqrt(m * m + 4.0 * eta2 * t * t)
    d_above = a + r_above
    above = (torch.sqrt(2.0 * eta2 / d_above), 2.0 * eta * t * torch.rsqrt((r_above + m) * d_above))
    r_below = torch.sqrt(m * m * t * t + 4.0 * eta2)
    d_below = t * a + r_below
    below = (safe_sqrt(2.0 * eta2 * t / d_below), 2.0 * eta * torch.rsqrt((r_below + m * t) * d_below))
    return below, above


def zenith_from_dolp_diffuse(rho: Tensor, eta: float | Tensor) -> Tensor:
    """Zenith angle of a diffuse surface from its DOLP (closed form, the inverse of dolp_diffuse).

    ``rho`` is clipped to [0, (η²−1)/(η²+1)] (so θ stays in [0, π/2]); NaN propagates.

    Args:
        rho: (B, ...) DOLP.
        eta: refractive index > 1: float, (B,) or a tensor broadcastable to ``rho``.

    Returns:
        (B, ...) zenith θ in [0, π/2].

    Example:
        >>> th = torch.tensor([0.3, 1.2], dtype=torch.float64)
        >>> torch.allclose(zenith_from_dolp_diffuse(dolp_diffuse(th, 1.5), 1.5), th)
        True
    """
    _check_float(rho, "rho")
    s, c = _diffuse_sincos(rho, as_eta(eta, rho))
    return torch.atan2(s, c)


def _diffuse_equivalent_dolp(rho: Tensor, eta: float | Tensor, interfaces: int | Tensor) -> Tensor:
    """The single-interface DOLP ``ρ_d = tanh(atanh(ρ) / k)`` that ``k`` transmissions turn into ``ρ``.

    ``rho`` is clipped to [0, ρ_k(90°)] first (the largest DOLP of ``k`` interfaces, kept below 1 by
    one ulp so that atanh and its gradient stay finite). Where ``k = 1`` ``rho`` passes unchanged,
    so the diffuse model's values are reproduced bit for bit. ``eta`` is already broadcast; a tensor
    ``interfaces`` (floating, broadcastable to ``rho``) selects k per element.
    """
    if not isinstance(interfaces, Tensor) and interfaces == 1:
        return rho
    rho_max = torch.tanh(interfaces * torch.atanh(torch.as_tensor(dolp_diffuse_max(eta), dtype=rho.dtype)))
    rho_max = rho_max.clamp(max=1.0 - torch.finfo(rho.dtype).eps)  # k atanh(ρ_d max) can round to 1 for large k
    equivalent = torch.tanh(torch.atanh(torch.minimum(rho.clamp(min=0.0), rho_max)) / interfaces)
    if not isinstance(interfaces, Tensor):
        return equivalent
    return torch.where(interfaces == 1, rho, equivalent)


def zenith_from_dolp_transmitted(rho: Tensor, eta: float | Tensor, interfaces: int = 2) -> Tensor:
    """Front zenith of a transparent body from the DOLP of light through ``interfaces`` surfaces.

    The inverse of dolp_transmitted in closed form: ``atanh ρ = k atanh ρ_d`` gives the
    single-interface DOLP ``ρ_d = tanh(atanh(ρ) / k)``, then the diffuse inverse. ``rho`` is clipped
    to [0, dolp_transmitted(π/2, η, k)] (θ stays in [0, π/2], finite at ρ → 1); NaN propagates.
    ``interfaces=1`` is zenith_from_dolp_diffuse.

    Args:
        rho: (B, ...) DOLP.
        eta: refractive index > 1: float, (B,) or a tensor broadcastable to ``rho``.
        interfaces: number of surfaces the light crosses (>= 1; 4 for a thin-walled vessel).

    Returns:
        (B, ...) zenith θ in [0, π/2].

    Example:
        >>> th = torch.tensor([0.3, 1.2], dtype=torch.float64)
        >>> torch.allclose(zenith_from_dolp_transmitted(dolp_transmitted(th, 1.52, 4), 1.52, 4), th)
        True
    """
    _check_float(rho, "rho")
    eta = as_eta(eta, rho)
    s, c = _diffuse_sincos(_diffuse_equivalent_dolp(rho, eta, _check_interfaces(interfaces)), eta)
    return torch.atan2(s, c)


def zenith_from_dolp_specular(rho: Tensor, eta: float | Tensor) -> tuple[Tensor, Tensor]:
    """Both zenith angles of a specular surface from its DOLP (closed form).

    ``rho`` is clipped to [0, 1]; at 1 both branches meet at Brewster's angle; at 0 they are 0
    and π/2. NaN propagates.

    Args:
        rho: (B, ...) DOLP.
        eta: refractive index > 1: float, (B,) or a tensor broadcastable to ``rho``.

    Returns:
        (below, above) Brewster's angle, each (B, ...) in radians.

    Example:
        >>> lo, hi = zenith_from_dolp_specular(torch.tensor(0.5, dtype=torch.float64), 1.5)
        >>> [round(float(dolp_specular(z, 1.5)), 6) for z in (lo, hi)]
        [0.5, 0.5]
    """
    _check_float(rho, "rho")
    (sb, cb), (sa, ca) = _specular_sincos(rho, as_eta(eta, rho))
    return torch.atan2(sb, cb), torch.atan2(sa, ca)


def dolp_specular_complex(zenith: Tensor, n: float | Tensor, k: float | Tensor) -> Tensor:
    """Specular DOLP ``(R_s − R_p)/(R_s + R_p)`` of a conductor with complex index ``n + ik``.

    For ``k = 0`` this equals dolp_specular. Real metals stay well below 1 (stainless steel peaks
    near 0.57 for n≈2.75, k≈3.8; aluminium near 0.14).

    Args:
        zenith: (B, ...) angle of incidence in [0, π/2] radians.
        n: real part (> 0) of the index: float, (B,) or broadcastable to ``zenith``.
        k: extinction coefficient (>= 0): float, (B,) or broadcastable to ``zenith``.

    Returns:
        (B, ...) DOLP in [0, 1].

    Example:
        >>> th = torch.tensor([0.4, 1.1], dtype=torch.float64)
        >>> torch.allclose(dolp_specular_complex(th, 1.5, 0.0), dolp_specular(th, 1.5))
        True
    """
    _check_float(zenith, "zenith")
    n_t = _as_param(n, zenith, "n")
    k_t = _as_param(k, zenith, "k")
    if bool((n_t <= 0).any()) or bool((k_t < 0).any()):
        raise ValueError("n must be > 0 and k >= 0")
    cdtype = torch.complex128 if zenith.dtype == torch.float64 else torch.complex64
    index2 = torch.complex(n_t, k_t).to(cdtype) ** 2
    s = torch.sin(zenith)
    c = torch.cos(zenith).to(cdtype)
    root = torch.sqrt(index2 - (s * s).to(cdtype))  # principal root: Re >= 0, Im >= 0
    rs = (c - root) / (c + root)
    rp = (index2 * c - root) / (index2 * c + root)
    r_s, r_p = rs.abs() ** 2, rp.abs() ** 2
    return safe_div(r_s - r_p, r_s + r_p)


def _as_param(v: float | Tensor, like: Tensor, name: str) -> Tensor:
    if isinstance(v, Tensor):
        if not v.is_floating_point():
            raise TypeError(f"{name} must be floating point, got {v.dtype}")
        v = v.to(device=like.device, dtype=like.dtype)
        if v.ndim == 1 and like.ndim > 1 and v.shape[0] == like.shape[0]:
            v = v.view(-1, *([1] * (like.ndim - 1)))
        try:
            ok = torch.broadcast_shapes(v.shape, like.shape) == like.shape
        except RuntimeError:
            ok = False
        if not ok:
            raise ValueError(f"{name} of shape {tuple(v.shape)} does not broadcast to {tuple(like.shape)}")
        return v.expand_as(like)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"{name} must be a float or a Tensor, got {type(v).__name__}")
    return torch.full_like(like, float(v))
