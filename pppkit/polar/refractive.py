"""Refractive index from measured DOLP and known normals: a robust, batched, differentiable fit.

Each pixel with a known normal has a zenith θ (from its viewing ray); the Fresnel DOLP model of
fresnel.py predicts its DOLP ``ρ(θ, η)`` (the mixed model adds a specular part of unknown
strength, see :func:`estimate_refractive_index`). The fit minimises the Huber loss of the DOLP residuals
over η in a bounded range: a grid over the range finds the global minimum (the loss need not be
convex in η), Newton steps on exact autograd derivatives polish it inside the grid cell, and one
more Newton step with the graph kept makes the result differentiable (at the minimum it changes
the value by nothing and gives the implicit-function-theorem gradient ``−(∂g/∂x) / (∂g/∂η)`` of the
loss gradient ``g``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal, NamedTuple

import torch
from torch import Tensor

from pppkit._checks import check_floating, check_shape
from pppkit.geometry.vectors import normalize_vectors

from ._math import tracks_grad
from .forward import _ray_frame_angles
from .fresnel import _check_interfaces, _dolp_diffuse_sc, _dolp_specular_sc, _dolp_transmitted_sc, _reflectance_sc
from .normals import _as_map, _check_dirs

__all__ = ["RefractiveIndexFit", "estimate_refractive_index"]

_KINDS = ("diffuse", "specular", "transmitted", "mixed")
_SH_SIZE = 9  # order-2 spherical harmonics: the mixed model's shading coefficients per image


class RefractiveIndexFit(NamedTuple):
    """Result of estimate_refractive_index, one entry per group (image, or object over images).

    Attributes:
        eta: (G,) fitted refractive index; NaN where ``determined`` is False.
        residual: (G,) median absolute DOLP residual over the informative pixels at the fit
            (NaN without informative pixels): how well the model explains the data.
        std: (G,) standard error of η (Huber M-estimator sandwich: ``Σψ(r)²J² / (Σψ'(r)J²)²``
            with ``J = ∂ρ/∂η``); inf where the data carry no information.
        num_informative: (G,) int64 number of pixels that entered the fit.
        determined: (G,) bool: at least ``min_pixels`` informative pixels (the mixed model: plus 9
            per image), ``std <= max_std``,
            ``residual <= max_residual`` and the fit strictly inside ``eta_range``.
    """

    eta: Tensor
    residual: Tensor
    std: Tensor
    num_informative: Tensor
    determined: Tensor


def _huber(r: Tensor, delta: float) -> Tensor:
    """Huber loss, twice differentiable by autograd away from ``|r| = delta``."""
    a = r.abs()
    return torch.where(a <= delta, 0.5 * r * r, delta * (a - 0.5 * delta))


def _group_sum(x: Tensor, gid: Tensor, num_groups: int) -> Tensor:
    """Sum of ``x`` (N, ...) per group index ``gid`` (N,) → (G, ...) (differentiable)."""
    return x.new_zeros((num_groups, *x.shape[1:])).index_add(0, gid, x)


def _group_median(x: Tensor, gid: Tensor, count: Tensor) -> Tensor:
    """Lower median of ``x`` (N,) per group ``gid`` (N,) with ``count`` (G,) members; NaN for empty groups."""
    order = torch.argsort(x)
    order = order[torch.argsort(gid[order], stable=True)]  # by group, ascending within each
    start = torch.cumsum(count, 0) - count
    at = (start + (count - 1).clamp(min=0) // 2).clamp(max=max(x.numel() - 1, 0))
    values = x[order][at] if x.numel() else x.new_zeros(count.shape)
    return torch.where(count > 0, values, torch.full_like(values, math.nan))


def _sh_basis(normals: Tensor) -> Tensor:
    """Order-2 real spherical-harmonic basis ``(N, 9)`` of unit ``normals (N, 3)`` (unnormalised)."""
    x, y, z = normals.unbind(1)
    return torch.stack([torch.ones_like(x), x, y, z, x * y, y * z, x * z, x * x - y * y, 3.0 * z * z - 1.0], 1)


def _mixed_design(
    eta_pix: Tensor, s2: Tensor, c: Tensor, shading_scale: Tensor, basis: Tensor
) -> tuple[Tensor, Tensor]:
    """Design ``(N, 9)`` and offset ``ρ_s (N,)`` of the mixed model ``ρ = design · coef − ρ_s``."""
    rho_d, rho_s = _dolp_diffuse_sc(s2, c, eta_pix), _dolp_specular_sc(s2, c, eta_pix)
    weight = (1.0 - _reflectance_sc(s2, c, eta_pix)) * (rho_d + rho_s) * shading_scale
    return weight[:, None] * basis, rho_s


def _least_squares_per_image(design: Tensor, target: Tensor, image: Tensor, num_images: int) -> Tensor:
    """Least-squares coefficients ``(B, K)`` per image (a tiny ridge keeps images without pixels solvable)."""
    gram = _group_sum(design[:, :, None] * design[:, None, :], image, num_images)
    rhs = _group_sum(design * target[:, None], image, num_images)
    trace = gram.diagonal(dim1=-2, dim2=-1).sum(-1)
    ridge = (1e-9 * trace + torch.finfo(gram.dtype).tiny ** 0.5)[:, None, None]
    eye = torch.eye(design.shape[1], dtype=gram.dtype, device=gram.device)
    return torch.linalg.solve(gram + ridge * eye, rhs)


class _PixelModel(NamedTuple):
    """The DOLP model of the informative pixels: ``data`` is ``(ρ, sin²θ, cos θ)``, for the mixed
    model followed by ``(albedo / S0, SH basis)``; ``image`` maps each pixel to its image."""

    kind: str
    image: Tensor
    num_images: int
    interfaces: int

    def coefficients(self, eta_pix: Tensor, data: tuple[Tensor, ...]) -> Tensor:
        """The mixed model's shading coefficients ``(B, 9)`` at per-pixel ``eta_pix``."""
        rho, s2, c, shading_scale, basis = data
        design, rho_s = _mixed_design(eta_pix, s2, c, shading_scale, basis)
        return _least_squares_per_image(design, rho + rho_s, self.image, self.num_images)

    def predict(self, eta_pix: Tensor, data: tuple[Tensor, ...], coef: Tensor | None = None) -> Tensor:
        """Model DOLP ``(N,)`` at per-pixel ``eta_pix``; the mixed model fits its coefficients unless given."""
        if self.kind == "diffuse":
            return _dolp_diffuse_sc(data[1], data[2], eta_pix)
        if self.kind == "specular":
            return _dolp_specular_sc(data[1], data[2], eta_pix)
        if self.kind == "transmitted":
            return _dolp_transmitted_sc(data[1], data[2], eta_pix, self.interfaces)
        design, rho_s = _mixed_design(eta_pix, *data[1:])
        coef = self.coefficients(eta_pix, data) if coef is None else coef
        return (design * coef[self.image]).sum(1) - rho_s


def _check_mask(x: Tensor, shape: tuple[int, ...], name: str) -> Tensor:
    if not isinstance(x, Tensor) or x.dtype != torch.bool:
        raise TypeError(f"{name} must be a bool Tensor, got {x.dtype if isinstance(x, Tensor) else type(x).__name__}")
    m = x[:, 0] if x.ndim == 4 and x.shape[1] == 1 else x
    if tuple(m.shape) != shape:
        raise ValueError(f"{name} must be {shape} or (B, 1, H, W), got {tuple(x.shape)}")
    return m


def _check_groups(groups: Tensor | None, batch: int) -> tuple[Tensor, int]:
    if groups is None:
        return torch.arange(batch), batch
    if not isinstance(groups, Tensor) or groups.dtype not in (torch.int32, torch.int64):
        raise TypeError("groups must be an int64 Tensor")
    if groups.shape != (batch,):
        raise ValueError(f"groups must be ({batch},), got {tuple(groups.shape)}")
    if batch and bool((groups < 0).any()):
        raise ValueError("groups must be >= 0")
    return groups.long(), int(groups.max()) + 1 if batch else 0


def estimate_refractive_index(
    dolp: Tensor,
    normals: Tensor,
    view_dirs: Tensor | None = None,
    mask: Tensor | None = None,
    kind: Literal["diffuse", "specular", "transmitted", "mixed"] = "diffuse",
    *,
    interfaces: int | None = None,
    aolp: Tensor | None = None,
    intensity: Tensor | None = None,
    albedo: Tensor | None = None,
    groups: Tensor | None = None,
    eta_range: tuple[float, float] = (1.0, 3.0),
    grid_size: int = 41,
    newton_steps: int = 8,
    delta: float = 0.02,
    min_zenith: float = math.radians(20.0),
    max_zenith: float = math.radians(85.0),
    min_pixels: int = 20,
    max_std: float = 0.1,
    max_residual: float = 0.05,
) -> RefractiveIndexFit:
    """Fit the refractive index η to measured DOLP given the surface normals (robust, batched, differentiable).

    The zenith of each pixel is the angle between its normal and its viewing ray; the fit
    minimises ``Σ huber(ρ_measured − ρ_model(θ, η), delta)`` over η in ``eta_range``. Models:

    - ``"diffuse"``: dolp_diffuse; ``"specular"``: dolp_specular (single reflection).
    - ``"transmitted"``: dolp_transmitted, light seen through a transparent body across
      ``interfaces`` surfaces at the front zenith (2 for solid glass, 4 for a thin-walled vessel).
      The front surface's own reflection of the surroundings is polarised across it and lowers
      the DOLP by an amount that depends on the surroundings; where it is strong the fit is biased
      or undetermined (docs/polarisation.md).
    - ``"mixed"`` (dielectrics; needs ``aolp`` and ``intensity``): every pixel is a diffuse part
      ``I_d`` plus a specular part ``S0 − I_d`` polarised across it, ``ρ = (I_d ρ_d − (S0 − I_d) ρ_s) / S0``.
      The diffuse shading is ``I_d = (1 − R(θ, η)) Σ_k c_k Y_k(n)``: Fresnel transmission times a
      Lambertian irradiance, which order-2 spherical harmonics ``Y_k`` of the normal describe
      (Ramamoorthi & Hanrahan 2001), with 9 coefficients per image (its lighting and a uniform
      albedo) fitted by least squares for every η. A textured object needs its ``albedo`` map
      (relative, any scale; e.g. the textured model rendered at the pose): the shading is then
      ``I_d = (1 − R) a(x) Σ_k c_k Y_k(n)``. Without it the texture reads as shading the
      spherical harmonics cannot follow, and the fit is biased or undetermined.

    With ``aolp`` the measured value is the DOLP projected on the normal's azimuth, ``ρ cos 2(φ − α)``
    (diffuse, transmitted, mixed) or ``−ρ cos 2(φ − α)`` (specular): unbiased by noise (DOLP itself is a
    magnitude, biased upward where the polarisation is weak) and negative where the other
    reflection dominates. Pixels enter the fit when in ``mask``, finite (and of positive intensity and albedo)
    and of zenith in [min_zenith, max_zenith] (near-fronto-parallel pixels carry almost no
    information on η; grazing ones have unreliable normals); leave saturated pixels
    (:func:`~pppkit.polar.saturated_pixels`) out of ``mask``, their DOLP is wrong. Gradients flow to
    ``dolp``, ``aolp``, ``intensity``, ``albedo``, ``normals`` and ``view_dirs`` (implicit function theorem).

    Args:
        dolp: (B, H, W) or (B, 1, H, W) measured DOLP.
        normals: (B, 3, H, W) camera-frame normals (normalised here; zero = background).
        view_dirs: (B, 3, H, W) unit viewing rays (view_directions); None = orthographic.
        mask: (B, H, W) or (B, 1, H, W) bool pixels of the object; None = non-zero normals.
        kind: ``"diffuse"``, ``"specular"``, ``"transmitted"`` or ``"mixed"`` model.
        interfaces: surfaces crossed by the light, ``"transmitted"`` only (>= 1; None = 2).
        aolp: (B, H, W) or (B, 1, H, W) measured AOLP (radians), optional (recommended; required by ``"mixed"``).
        intensity: (B, H, W) or (B, 1, H, W) measured intensity S0 (any scale), ``"mixed"`` only.
        albedo: (B, H, W) or (B, 1, H, W) relative diffuse albedo (luminance, any scale; pixels
            <= 0 are left out), ``"mixed"`` only; None = uniform.
        groups: (B,) int64 group of each image: images of one group share one η (an object seen
            in several images); None = one η per image.
        eta_range: (low, high) search range, 1 <= low < high.
        grid_size: number of grid values over the range (>= 2).
        newton_steps: Newton steps after the grid search.
        delta: Huber threshold on the DOLP residual (about the DOLP noise level).
        min_zenith: smallest zenith (radians) of an informative pixel.
        max_zenith: largest zenith (radians, < π/2).
        min_pixels: fewest informative pixels for a determined fit (``"mixed"``: beyond the 9
            shading coefficients of each image).
        max_std: largest standard error of a determined fit.
        max_residual: largest median absolute DOLP residual of a determined fit (a model that
            does not describe the data, e.g. a real index for a metal, gives a large one).

    Returns:
        RefractiveIndexFit with (G,) fields, G = B without ``groups``, else ``groups.max() + 1``.
        For ``"mixed"`` the standard error holds the shading coefficients at their fit.

    Example:
        >>> from pppkit.polar import dolp_diffuse, sphere_normals
        >>> n, _, m = sphere_normals(64, 64, dtype=torch.float64)
        >>> rho = dolp_diffuse(torch.acos((-n[:, 2]).clamp(0, 1)), 1.5)
        >>> fit = estimate_refractive_index(rho, n, None, m)
        >>> round(float(fit.eta), 6), bool(fit.determined)
        (1.5, True)
    """
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
    if kind == "mixed" and (aolp is None or intensity is None):
        raise ValueError("kind='mixed' needs aolp= and intensity= (the specular part is what S0 leaves)")
    for name, given, owner in (
        ("intensity", intensity, "mixed"),
        ("albedo", albedo, "mixed"),
        ("interfaces", interfaces, "transmitted"),
    ):
        if kind != owner and given is not None:
            raise ValueError(f"{name} is used by kind={owner!r} only, got it with kind={kind!r}")
    num_interfaces = _check_interfaces(2 if interfaces is None else interfaces)
    check_floating(check_shape(normals, "normals", ("B", 3, "H", "W")), "normals")
    b, _, h, w = normals.shape
    lo, hi = (float(e) for e in eta_range)
    if not 1.0 <= lo < hi:
        raise ValueError(f"eta_range must be (low, high) with 1 <= low < high, got {eta_range}")
    if int(grid_size) < 2 or int(newton_steps) < 0:
        raise ValueError(f"grid_size must be >= 2 and newton_steps >= 0, got {grid_size}, {newton_steps}")
    if not delta > 0:
        raise ValueError(f"delta must be > 0, got {delta}")
    if not 0.0 <= min_zenith < max_zenith < math.pi / 2:
        raise ValueError(f"need 0 <= min_zenith < max_zenith < pi/2, got {min_zenith}, {max_zenith}")
    gids, num_groups = _check_groups(groups, b)
    data, keep = _informative_pixels(
        dolp, normals, view_dirs, mask, kind, aolp, intensity, albedo, (min_zenith, max_zenith)
    )
    image = keep.nonzero()[:, 0]
    gid = gids.to(keep.device)[image]
    count = torch.bincount(gid, minlength=num_groups)
    model = _PixelModel(kind, image, b, num_interfaces)

    def loss(eta: Tensor, data: tuple[Tensor, ...]) -> Tensor:  # (G,) -> (G,)
        return _group_sum(_huber(data[0] - model.predict(eta[gid], data), delta), gid, num_groups)

    eta, inside = _minimise(loss, data, num_groups, (lo, hi), int(grid_size), int(newton_steps))
    std, residual = _uncertainty(model, eta[gid].detach(), data, gid, num_groups, count, delta)
    needed = int(min_pixels) + (
        _SH_SIZE * _group_sum((torch.bincount(image, minlength=b) > 0).long(), gids.to(keep.device), num_groups)
        if kind == "mixed"
        else 0
    )
    determined = (count >= needed) & (std <= max_std) & (residual <= max_residual) & inside
    eta = torch.where(determined, eta, torch.full_like(eta, math.nan))
    return RefractiveIndexFit(eta, residual, std, count, determined)


def _informative_pixels(
    dolp: Tensor,
    normals: Tensor,
    view_dirs: Tensor | None,
    mask: Tensor | None,
    kind: str,
    aolp: Tensor | None,
    intensity: Tensor | None,
    albedo: Tensor | None,
    zenith_range: tuple[float, float],
) -> tuple[tuple[Tensor, ...], Tensor]:
    """Checked inputs → the :class:`_PixelModel` data of the informative pixels (the measured,
    projected DOLP, sin²θ, cos θ, each ``(N,)``; for the mixed model also albedo / S0 and the SH
    basis of the normal) and their ``(B, H, W)`` mask."""
    b, _, h, w = normals.shape
    rho = _as_map(dolp, "dolp")
    if tuple(rho.shape) != (b, h, w):
        raise ValueError(f"dolp must be ({b}, {h}, {w}) or ({b}, 1, {h}, {w}), got {tuple(dolp.shape)}")
    if view_dirs is not None:
        _check_dirs(view_dirs, (b, 3, h, w))
    c, s2, cos2a, sin2a = (x[:, 0] for x in _ray_frame_angles(normals, view_dirs))
    if aolp is not None:
        phi = _as_map(aolp, "aolp")
        if phi.shape != rho.shape:
            raise ValueError(f"aolp {tuple(aolp.shape)} and dolp {tuple(dolp.shape)} must have the same shape")
        sign = -1.0 if kind == "specular" else 1.0  # specular AOLP is α − π/2
        rho = sign * rho * (torch.cos(2.0 * phi) * cos2a + torch.sin(2.0 * phi) * sin2a)
    keep = _check_mask(mask, (b, h, w), "mask") if mask is not None else normals.detach().abs().sum(1) > 0
    cd = c.detach()
    keep = keep & torch.isfinite(rho.detach()) & torch.isfinite(cd)
    keep = keep & (cd <= math.cos(zenith_range[0])) & (cd >= math.cos(zenith_range[1]))
    if intensity is None:
        return (rho[keep], s2[keep], c[keep]), keep
    s0 = _as_map(intensity, "intensity")
    if s0.shape != rho.shape:
        raise ValueError(f"intensity {tuple(intensity.shape)} and dolp {tuple(dolp.shape)} must have the same shape")
    keep = keep & torch.isfinite(s0.detach()) & (s0.detach() > 0)
    if albedo is None:
        a = s0.new_ones(())
    else:
        a = _as_map(albedo, "albedo")
        if a.shape != rho.shape:
            raise ValueError(f"albedo {tuple(albedo.shape)} and dolp {tuple(dolp.shape)} must have the same shape")
        keep = keep & torch.isfinite(a.detach()) & (a.detach() > 0)
    unit = normalize_vectors(normals, dim=1)
    # the diffuse part is albedo × smooth shading, relative to S0 (selected first: S0 is 0 off the object)
    shading_scale = a.expand_as(s0)[keep] / s0[keep]
    return (rho[keep], s2[keep], c[keep], shading_scale, _sh_basis(unit.permute(0, 2, 3, 1)[keep])), keep


def _minimise(
    loss: Callable[[Tensor, tuple[Tensor, ...]], Tensor],
    data: tuple[Tensor, ...],
    num_groups: int,
    eta_range: tuple[float, float],
    grid_size: int,
    newton_steps: int,
) -> tuple[Tensor, Tensor]:
    """η ``(G,)`` minimising the separable loss: a grid over the range for the global minimum,
    safeguarded Newton inside the grid cell, one more step with the graph (the IFT gradient);
    and whether each η is strictly inside the range."""
    lo, hi = eta_range
    fixed = tuple(x.detach() for x in data)
    with torch.no_grad():
        grid = torch.linspace(lo, hi, grid_size, dtype=fixed[0].dtype, device=fixed[0].device)
        table = torch.stack([loss(g.expand(num_groups), fixed) for g in grid], dim=1)  # (G, grid_size)
        eta = grid[table.argmin(1)]
        step = (hi - lo) / (grid_size - 1)
        low, high = (eta - step).clamp(min=lo), (eta + step).clamp(max=hi)
    for _ in range(newton_steps):
        eta = _newton_step(eta, lambda e: loss(e, fixed), keep_graph=False)
        eta = torch.minimum(torch.maximum(eta, low), high).detach()
    inside = (eta > lo) & (eta < hi)
    if tracks_grad(*data):
        eta = torch.where(inside, _newton_step(eta, lambda e: loss(e, data), keep_graph=True), eta)
    return eta, inside


def _uncertainty(
    model: _PixelModel,
    eta_pix: Tensor,
    data: tuple[Tensor, ...],
    gid: Tensor,
    num_groups: int,
    count: Tensor,
    delta: float,
) -> tuple[Tensor, Tensor]:
    """Standard error ``(G,)`` (Huber sandwich with ``J = ∂ρ/∂η`` per pixel) and median absolute
    residual at the fitted per-pixel ``eta_pix``; the mixed model's coefficients are held at their fit."""
    fixed = tuple(x.detach() for x in data)
    coef = model.coefficients(eta_pix, fixed) if model.kind == "mixed" else None
    with torch.enable_grad():
        e_pix = eta_pix.clone().requires_grad_(True)
        pred = model.predict(e_pix, fixed, coef)
        (jac,) = torch.autograd.grad(pred.sum(), e_pix) if pred.numel() else (torch.zeros_like(e_pix),)
    r = fixed[0] - pred.detach()
    psi = r.clamp(-delta, delta)
    info = _group_sum((r.abs() <= delta).to(r.dtype) * jac * jac, gid, num_groups)
    spread = _group_sum(psi * psi * jac * jac, gid, num_groups)
    std = torch.where(info > 0, spread.sqrt() / info, torch.full_like(info, math.inf))
    return std, _group_median(r.abs(), gid, count)


def _newton_step(eta: Tensor, loss: Callable[[Tensor], Tensor], keep_graph: bool) -> Tensor:
    """``η − g/H`` with g, H the first and second derivatives of the separable (G,) loss (exact,
    by autograd); a step along −g of the grid-cell scale where H <= 0."""
    with torch.enable_grad():
        e = eta.detach().requires_grad_(True)
        total = loss(e).sum()
        if not total.requires_grad:  # no pixels at all
            return eta
        (g,) = torch.autograd.grad(total, e, create_graph=True)
        if not g.requires_grad:  # the loss is constant in η (no pixels)
            return eta
        (hess,) = torch.autograd.grad(g.sum(), e, create_graph=keep_graph)
    if not keep_graph:
        g, hess = g.detach(), hess.detach()
    ok = hess > 0
    return e.detach() - torch.where(ok, g / torch.where(ok, hess, 1.0), torch.sign(g) * 1e-3)
