"""Viewing rays and the physical normal priors (diffuse and both specular candidates).

A normal with azimuth α and zenith θ is ``n = (cos α sin θ, sin α sin θ, −cos θ)`` in the camera frame
(x right, y down, z forward), facing the camera. Orthographically θ is measured from the optical
axis. With per-pixel viewing rays ``d`` the same local normal is rotated by the rotation taking the
optical axis onto ``d`` (so θ is measured from the ray); the forward model uses the inverse rotation.
"""

from __future__ import annotations

import torch
from torch import Tensor

from pppkit._checks import check_floating, check_shape
from pppkit.geometry.camera import inverse_3x3
from pppkit.geometry.vectors import normalize_vectors

from ._math import as_eta
from .fresnel import _diffuse_sincos, _specular_sincos

__all__ = ["physical_normals", "rotate_from_optical_axis", "rotate_to_optical_axis", "view_directions"]


def view_directions(K: Tensor, height: int, width: int) -> Tensor:
    """Unit viewing rays ``K⁻¹ (u, v, 1)`` through every pixel centre (pixel (u, v) at integer coordinates).

    Args:
        K: (B, 3, 3) camera intrinsics.
        height: image height H.
        width: image width W.

    Returns:
        (B, 3, H, W) unit rays in the camera frame (z > 0).

    Example:
        >>> K = torch.tensor([[[100.0, 0, 1], [0, 100.0, 1], [0, 0, 1]]])
        >>> view_directions(K, 3, 3)[0, :, 1, 1].tolist()
        [0.0, 0.0, 1.0]
    """
    if not isinstance(K, Tensor) or not K.is_floating_point():
        raise TypeError(f"K must be a floating-point Tensor, got {type(K).__name__}")
    if K.ndim != 3 or K.shape[1:] != (3, 3):
        raise ValueError(f"K must be (B, 3, 3), got {tuple(K.shape)}")
    if int(height) < 1 or int(width) < 1:
        raise ValueError(f"height and width must be >= 1, got {height}, {width}")
    v, u = torch.meshgrid(
        torch.arange(int(height), device=K.device, dtype=K.dtype),
        torch.arange(int(width), device=K.device, dtype=K.dtype),
        indexing="ij",
    )
    pix = torch.stack([u, v, torch.ones_like(u)], dim=0).reshape(3, -1)
    rays = inverse_3x3(K) @ pix  # (B, 3, HW); closed form: exports to ONNX
    rays = normalize_vectors(rays, dim=1)
    return rays.reshape(K.shape[0], 3, int(height), int(width))


def _rotate_components(view_dirs: Tensor, v: Tensor, inverse: bool) -> tuple[Tensor, Tensor, Tensor]:
    """Apply R (or Rᵀ), the rotation taking (0, 0, 1) onto each unit ray, to vectors along dim 1.

    Rodrigues' formula with the axis z × d written out: R = I + [a]× + [a]×² / (1 + d_z). It is
    exact and smooth on the optical axis (d = (0, 0, 1) gives the identity) and needs d_z > −1.
    Returns the x, y, z components (dim 1 removed), which callers that only need components use
    without stacking them.
    """
    dx, dy, dz = view_dirs.unbind(1)
    vx, vy, vz = v.unbind(1)
    f = 1.0 / (1.0 + dz)
    xx, xy, yy = 1.0 - dx * dx * f, -dx * dy * f, 1.0 - dy * dy * f
    sign = -1.0 if inverse else 1.0
    out_x = xx * vx + xy * vy + sign * dx * vz
    out_y = xy * vx + yy * vy + sign * dy * vz
    out_z = -sign * (dx * vx + dy * vy) + dz * vz
    return out_x, out_y, out_z


def _rotate(view_dirs: Tensor, v: Tensor, inverse: bool) -> Tensor:
    """_rotate_components stacked back along dim 1."""
    return torch.stack(_rotate_components(view_dirs, v, inverse), dim=1)


def _check_dirs(view_dirs: Tensor, like_shape: tuple[int, ...], name: str = "view_dirs") -> None:
    """``view_dirs`` must be floating-point rays ``(B, 3, H, W)`` of the shape ``like_shape``."""
    check_floating(check_shape(view_dirs, name, (like_shape[0], 3, *like_shape[2:])), name)


def rotate_from_optical_axis(vectors: Tensor, view_dirs: Tensor) -> Tensor:
    """Rotate ray-local vectors to the camera frame by the rotation taking the optical axis onto each ray.

    Args:
        vectors: (B, 3, H, W) vectors in each pixel's ray frame (its z axis is the ray).
        view_dirs: (B, 3, H, W) unit rays.

    Returns:
        (B, 3, H, W) camera-frame vectors.

    Example:
        >>> d = torch.tensor([0.6, 0.0, 0.8]).view(1, 3, 1, 1)
        >>> z = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1)
        >>> rotate_from_optical_axis(z, d).flatten().tolist() == d.flatten().tolist()
        True
    """
    _check_dirs(view_dirs, tuple(vectors.shape))
    return _rotate(view_dirs, vectors, inverse=False)


def rotate_to_optical_axis(vectors: Tensor, view_dirs: Tensor) -> Tensor:
    """Inverse of rotate_from_optical_axis: camera-frame vectors to each pixel's ray frame.

    Args:
        vectors: (B, 3, H, W) camera-frame vectors.
        view_dirs: (B, 3, H, W) unit rays.

    Returns:
        (B, 3, H, W) vectors in the ray frames.

    Example:
        >>> d = torch.tensor([0.6, 0.0, 0.8]).view(1, 3, 1, 1)
        >>> [round(x, 6) + 0.0 for x in rotate_to_optical_axis(d, d).flatten().tolist()]
        [0.0, 0.0, 1.0]
    """
    _check_dirs(view_dirs, tuple(vectors.shape))
    return _rotate(view_dirs, vectors, inverse=True)


def _normals_from_angles(
    cos_a: Tensor,
    sin_a: Tensor,
    dolp: Tensor,
    eta: float | Tensor,
    view_dirs: Tensor | None,
    diffuse_dolp: Tensor | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """The three normal maps from cos/sin of the AOLP and the DOLP, all (B, H, W).

    ``diffuse_dolp``: the single-interface DOLP the diffuse branch inverts, when it is not ``dolp``
    (light through several interfaces, see fresnel._diffuse_equivalent_dolp).
    """
    sd, cd = _diffuse_sincos(dolp if diffuse_dolp is None else diffuse_dolp, eta)
    (s1, c1), (s2, c2) = _specular_sincos(dolp, eta)
    n_d = torch.stack([cos_a * sd, sin_a * sd, -cd], dim=1)
    # specular azimuth is AOLP + π/2: (cos, sin) -> (−sin, cos)
    n_s1 = torch.stack([-sin_a * s1, cos_a * s1, -c1], dim=1)
    n_s2 = torch.stack([-sin_a * s2, cos_a * s2, -c2], dim=1)
    if view_dirs is not None:
        n_d, n_s1, n_s2 = (_rotate(view_dirs, n, inverse=False) for n in (n_d, n_s1, n_s2))
    return n_d, n_s1, n_s2


def _as_map(x: Tensor, name: str) -> Tensor:
    if not isinstance(x, Tensor) or not x.is_floating_point():
        raise TypeError(f"{name} must be a floating-point Tensor")
    if x.ndim == 4 and x.shape[1] == 1:
        return x[:, 0]
    if x.ndim != 3:
        raise ValueError(f"{name} must be (B, H, W) or (B, 1, H, W), got {tuple(x.shape)}")
    return x


def physical_normals(
    aolp: Tensor,
    dolp: Tensor,
    eta: float | Tensor,
    view_dirs: Tensor | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """Physical normal priors: diffuse ``n_d`` and the two specular candidates ``n_s1`` (θ below
    Brewster's angle) and ``n_s2`` (above), azimuth π-ambiguous as the AOLP is.

    Diffuse azimuth = AOLP, specular azimuth = AOLP + π/2. DOLP above the diffuse maximum
    ``(η²−1)/(η²+1)`` gives θ_d = 90° (no normals facing away); DOLP above 1 is clipped to 1.

    Args:
        aolp: (B, H, W) (or (B, 1, H, W)) angle of linear polarisation, radians.
        dolp: (B, H, W) (or (B, 1, H, W)) degree of linear polarisation.
        eta: refractive index > 1: float, (B,) or a tensor broadcastable to (B, H, W).
        view_dirs: (B, 3, H, W) unit viewing rays (see view_directions); None = orthographic.

    Returns:
        (n_d, n_s1, n_s2), each (B, 3, H, W), unit, camera frame, facing the camera (n · ray <= 0).

    Example:
        >>> n_d, n_s1, n_s2 = physical_normals(torch.zeros(1, 2, 2), torch.zeros(1, 2, 2), 1.5)
        >>> n_d[0, :, 0, 0].tolist(), n_s2[0, :, 0, 0].tolist()
        ([0.0, 0.0, -1.0], [-0.0, 1.0, -0.0])
    """
    aolp = _as_map(aolp, "aolp")
    dolp = _as_map(dolp, "dolp")
    if aolp.shape != dolp.shape:
        raise ValueError(f"aolp {tuple(aolp.shape)} and dolp {tuple(dolp.shape)} must have the same shape")
    if view_dirs is not None:
        _check_dirs(view_dirs, (aolp.shape[0], 3, *aolp.shape[1:]))
    eta = as_eta(eta, dolp)
    return _normals_from_angles(torch.cos(aolp), torch.sin(aolp), dolp, eta, view_dirs)
