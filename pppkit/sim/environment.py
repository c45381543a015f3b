"""Non-uniform lighting and textures for the simulator (camera frame, numpy, seeded).

A uniform environment would cancel the polarisation of smooth dielectrics (reflected and
transmitted parts), so every environment here is non-uniform: a sky-like gradient, a few bright
rectangular panels (area lights, windows) and a low-frequency texture, stored as an
equirectangular radiance map in the camera frame. Diffuse irradiance uses its order-2 spherical
harmonics (Ramamoorthi and Hanrahan 2001); glossy lobes sample a Gaussian-blurred copy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

__all__ = [
    "Environment",
    "ProceduralTexture",
    "sample_environment",
    "sample_texture",
    "smooth_noise",
]

_SH_A = np.array([math.pi] + [2 * math.pi / 3] * 3 + [math.pi / 4] * 5)


def _sh_basis(d: np.ndarray) -> np.ndarray:
    """Real SH basis up to l = 2 for unit directions ``(N, 3)`` -> ``(N, 9)``."""
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    return np.stack(
        [
            np.full_like(x, 0.282095),
            0.488603 * y,
            0.488603 * z,
            0.488603 * x,
            1.092548 * x * y,
            1.092548 * y * z,
            0.315392 * (3 * z * z - 1),
            1.092548 * x * z,
            0.546274 * (x * x - y * y),
        ],
        axis=1,
    )


def _bilinear_wrap(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup of ``img (H, W, C)`` at continuous texel coords; u wraps, v clamps."""
    h, w = img.shape[:2]
    u = u - 0.5
    v = np.clip(v - 0.5, 0.0, h - 1.0)
    u0 = np.floor(u).astype(np.int64)
    v0 = np.minimum(np.floor(v).astype(np.int64), h - 2)
    fu = (u - u0)[:, None].astype(np.float32)
    fv = (v - v0)[:, None].astype(np.float32)
    u0 %= w
    u1 = (u0 + 1) % w
    top = img[v0, u0] * (1 - fu) + img[v0, u1] * fu
    bot = img[v0 + 1, u0] * (1 - fu) + img[v0 + 1, u1] * fu
    return top * (1 - fv) + bot * fv


@dataclass
class Environment:
    """Equirectangular radiance map in the camera frame.

    Texel row ``v`` measures the angle from ``up`` (a unit camera-frame vector, usually near
    image-up ``-y``); column ``u`` the azimuth about it.

    Args:
        radiance: ``(He, We, 3)`` float32 linear RGB radiance.
        up: ``(3,)`` unit vector of the map's pole.
    """

    radiance: np.ndarray
    up: np.ndarray
    _blurred: dict[float, np.ndarray] = field(default_factory=dict, repr=False)
    _sh: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        up = np.asarray(self.up, dtype=np.float64)
        self.up = up / np.linalg.norm(up)
        helper = np.array([1.0, 0.0, 0.0]) if abs(self.up[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
        e1 = np.cross(self.up, helper)
        self._e1 = e1 / np.linalg.norm(e1)
        self._e2 = np.cross(self.up, self._e1)

    def texel_directions(self) -> np.ndarray:
        """Unit directions of texel centres ``(He, We, 3)``."""
        h, w = self.radiance.shape[:2]
        theta = (np.arange(h) + 0.5) / h * math.pi
        phi = (np.arange(w) + 0.5) / w * 2 * math.pi - math.pi
        st, ct = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
        cp, sp = np.cos(phi)[None, :, None], np.sin(phi)[None, :, None]
        return ct * self.up + st * (cp * self._e1 + sp * self._e2)

    def _texel_coords(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, w = self.radiance.shape[:2]
        c = np.clip(d @ self.up, -1.0, 1.0)
        phi = np.arctan2(d @ self._e2, d @ self._e1)
        return (phi + math.pi) / (2 * math.pi) * w, np.arccos(c) / math.pi * h

    def lookup(self, directions: np.ndarray, roughness: float = 0.0) -> np.ndarray:
        """Radiance seen along unit ``directions (N, 3)`` -> ``(N, 3)``, blurred by ``roughness`` (rad)."""
        img = self.radiance if roughness <= 0 else self.blurred(roughness)
        u, v = self._texel_coords(directions)
        return _bilinear_wrap(img, u, v)

    def blurred(self, roughness: float) -> np.ndarray:
        """Map blurred by a Gaussian of ``roughness`` radians (cached; azimuth wraps)."""
        key = round(float(roughness), 4)
        if key not in self._blurred:
            h = self.radiance.shape[0]
            sigma = max(key / (math.pi / h), 0.3)
            pad = math.ceil(3 * sigma) + 1
            padded = np.concatenate([self.radiance[:, -pad:], self.radiance, self.radiance[:, :pad]], axis=1)
            out = cv2.GaussianBlur(
                padded,
                (0, 0),
                sigmaX=sigma,
                sigmaY=sigma,
                borderType=cv2.BORDER_REFLECT,
            )
            self._blurred[key] = np.ascontiguousarray(out[:, pad:-pad])
        return self._blurred[key]

    @property
    def sh(self) -> np.ndarray:
        """Order-2 SH coefficients of the radiance ``(9, 3)`` (cached)."""
        if self._sh is None:
            h, w = self.radiance.shape[:2]
            d = self.texel_directions().reshape(-1, 3)
            theta = (np.arange(h) + 0.5) / h * math.pi
            d_omega = (2 * math.pi / w) * (math.pi / h) * np.repeat(np.sin(theta), w)
            self._sh = _sh_basis(d).T @ (self.radiance.reshape(-1, 3) * d_omega[:, None])
        return self._sh

    def irradiance(self, normals: np.ndarray) -> np.ndarray:
        """Irradiance ``E(n)`` on surfaces with unit ``normals (N, 3)`` -> ``(N, 3)`` (no shadowing)."""
        return np.maximum(_sh_basis(normals) @ (self.sh * _SH_A[:, None]), 0.0).astype(np.float32)


def smooth_noise(
    rng: np.random.Generator,
    shape: tuple[int, int],
    cells: tuple[int, int],
    channels: int = 1,
) -> np.ndarray:
    """Low-frequency noise image in [0, 1] ``(H, W, channels)``: random lattice, bicubic upsampling."""
    lattice = rng.random((cells[0], cells[1], channels)).astype(np.float32)
    out = cv2.resize(lattice, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return np.clip(out.reshape(shape[0], shape[1], channels), 0.0, 1.0)


def _color_temperature(rng: np.random.Generator) -> np.ndarray:
    """A light colour between warm (~3000 K) and cool (~7000 K), unit mean."""
    warm, cool = np.array([1.25, 0.98, 0.72]), np.array([0.85, 0.98, 1.2])
    c = warm + (cool - warm) * rng.random()
    return c / c.mean()


def sample_environment(
    rng: np.random.Generator,
    size: tuple[int, int] = (64, 128),
    num_panels: tuple[int, int] = (2, 5),
    panel_gain: tuple[float, float] = (4.0, 14.0),
) -> Environment:
    """Random non-uniform environment: sky gradient + bright panels + low-frequency texture.

    Args:
        rng: numpy generator (all randomness comes from it).
        size: ``(He, We)`` of the equirectangular map.
        num_panels: inclusive range of the number of rectangular bright panels.
        panel_gain: range of panel radiance relative to the mean background radiance.

    Returns:
        An :class:`Environment` with mean radiance around 0.3.

    Example:
        >>> env = sample_environment(np.random.default_rng(0))
        >>> env.radiance.shape, bool(env.radiance.min() > 0)
        ((64, 128, 3), True)
    """
    tilt = rng.normal(0.0, 0.25, size=3)
    up = np.array([0.0, -1.0, 0.0]) + np.array([tilt[0], 0.0, tilt[2]])
    env = Environment(np.zeros((*size, 3), np.float32), up)
    d = env.texel_directions()
    elev = d @ env.up  # 1 at the pole (up), -1 below
    sky, ground = (
        _color_temperature(rng) * rng.uniform(0.25, 0.5),
        _color_temperature(rng) * rng.uniform(0.05, 0.15),
    )
    s = 0.5 + 0.5 * np.tanh(3.0 * elev)[..., None]
    radiance = ground * (1 - s) + sky * s
    radiance = radiance * (0.55 + 0.9 * smooth_noise(rng, size, (6, 12), 3))  # textured room / clouds
    for _ in range(int(rng.integers(num_panels[0], num_panels[1] + 1))):
        c = rng.normal(size=3)
        c += env.up * abs(rng.normal(1.0, 0.5))  # panels mostly above the horizon
        c /= np.linalg.norm(c)
        a = np.cross(c, env._e1 if abs(c @ env._e1) < 0.9 else env._e2)
        a /= np.linalg.norm(a)
        b = np.cross(c, a)
        half = np.tan(rng.uniform(math.radians(4), math.radians(22), size=2))
        cos_c = np.maximum(d @ c, 1e-6)
        x, y = (d @ a) / cos_c, (d @ b) / cos_c
        soft = 0.15 * half
        inside = (
            np.clip((half[0] - np.abs(x)) / soft[0] + 0.5, 0, 1)
            * np.clip((half[1] - np.abs(y)) / soft[1] + 0.5, 0, 1)
            * (d @ c > 0)
        )
        radiance = radiance + inside[..., None] * _color_temperature(rng) * rng.uniform(*panel_gain) * 0.3
    env.radiance = radiance.astype(np.float32)
    return env


@dataclass
class ProceduralTexture:
    """Albedo texture as a function of 2D or 3D coordinates (metres), evaluated anywhere.

    Args:
        kind: ``"stripes"``, ``"checker"``, ``"noise"``, ``"label"`` or ``"wood"``.
        color_a / color_b: ``(3,)`` linear albedos mixed by the pattern.
        scale: pattern period in metres.
        direction: ``(D,)`` unit vector of the stripe / grain direction.
        lattice: random lattice for noise-based patterns ``(G, G, G)``.
    """

    kind: str
    color_a: np.ndarray
    color_b: np.ndarray
    scale: float
    direction: np.ndarray
    lattice: np.ndarray

    _UPSAMPLE = 16

    def _noise_image(self) -> np.ndarray:
        """Periodic smooth 2D noise image: a lattice slice upsampled bicubically (cached)."""
        img = getattr(self, "_image", None)
        if img is None:
            f, pad = self._UPSAMPLE, 2
            g = self.lattice.shape[0]
            padded = np.pad(self.lattice[:, :, 0].astype(np.float32), pad, mode="wrap")
            up = cv2.resize(
                padded,
                ((g + 2 * pad) * f, (g + 2 * pad) * f),
                interpolation=cv2.INTER_CUBIC,
            )
            img = np.ascontiguousarray(np.clip(up[pad * f : (pad + g) * f, pad * f : (pad + g) * f], 0.0, 1.0))
            self._image = img
        return img

    def _noise(self, p: np.ndarray) -> np.ndarray:
        """Value noise of period ``scale`` at points ``(..., D)``, D in {2, 3}, in [0, 1] -> ``(...)``."""
        g = self.lattice.shape[0]
        if p.shape[-1] == 2:
            # 2D (background planes, full images): bilinear lookup in a pre-smoothed image (cv2.remap)
            coords = (p * np.float32(2.0 * self._UPSAMPLE / self.scale)).astype(np.float32)
            grid = coords if coords.ndim == 3 else None
            if grid is None:  # (N, 2): pad into rows of a 2D map
                n, width = len(coords), 1024
                rows = -(-n // width)
                grid = np.zeros((rows * width, 2), np.float32)
                grid[:n] = coords
                grid = grid.reshape(rows, width, 2)
            out = cv2.remap(
                self._noise_image(),
                grid,
                None,
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_WRAP,
            )
            return out if coords.ndim == 3 else out.reshape(-1)[: len(coords)]
        q = p.reshape(-1, 3).astype(np.float64) / self.scale * 2.0
        i0 = np.floor(q).astype(np.int64)
        f = q - i0
        f = f * f * (3 - 2 * f)
        out = np.zeros(len(q))
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    w = (
                        (f[:, 0] if dx else 1 - f[:, 0])
                        * (f[:, 1] if dy else 1 - f[:, 1])
                        * (f[:, 2] if dz else 1 - f[:, 2])
                    )
                    out += (
                        w
                        * self.lattice[
                            (i0[:, 0] + dx) % g,
                            (i0[:, 1] + dy) % g,
                            (i0[:, 2] + dz) % g,
                        ]
                    )
        return out.reshape(p.shape[:-1]).astype(np.float32)

    def _label(self, p: np.ndarray) -> np.ndarray:
        """Printed label around the z axis at points ``(..., 3)`` -> ``(...)`` in {0, 1}.

        A band ``|z| < 1.5 scale`` holds a panel over the first 40 % of the circumference and
        one helical stripe that climbs the band once around (printed inverted on the panel):
        no rotation about z maps the label onto itself, and the stripe's height gives the
        azimuth from any side.
        """
        half = np.float32(1.5 * self.scale)
        frac = np.mod(np.arctan2(p[..., 1], p[..., 0]) / np.float32(2 * math.pi), 1.0)
        stripe = np.abs(p[..., 2] - half * (2 * frac - 1)) < 0.25 * half
        printed = (frac < 0.4) ^ stripe
        return (printed & (np.abs(p[..., 2]) < half)).astype(np.float32)

    def pattern(self, points: np.ndarray) -> np.ndarray:
        """Mixing weight of ``color_b`` ``(...)`` in [0, 1] at ``points (..., D)`` (float32)."""
        p = np.asarray(points, dtype=np.float32)
        if self.kind == "stripes":
            m = 0.5 + 0.5 * np.sign(
                np.sin(p @ (self.direction[: p.shape[-1]] * (2 * math.pi / self.scale)).astype(np.float32))
            )
        elif self.kind == "checker":
            m = (np.floor(p * np.float32(1.0 / self.scale)).astype(np.int32).sum(axis=-1) % 2).astype(np.float32)
        elif self.kind == "label":
            m = self._label(p)
        elif self.kind == "wood":
            along = p @ (self.direction[: p.shape[-1]] * (8 * math.pi / self.scale)).astype(np.float32)
            m = 0.5 + 0.5 * np.sin(along + 6 * self._noise(p))
        else:
            m = self._noise(p)
        return np.asarray(m, dtype=np.float32)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Albedo ``(..., 3)`` at ``points (..., D)`` (float32)."""
        return self.color_a + (self.color_b - self.color_a) * self.pattern(points)[..., None]

    def image(self, points: np.ndarray) -> np.ndarray:
        """Albedo channel-first ``(3, H, W)`` at ``points (H, W, D)`` (float32)."""
        m = self.pattern(points)
        return self.color_a[:, None, None] + (self.color_b - self.color_a)[:, None, None] * m


def sample_texture(
    rng: np.random.Generator,
    kind: str | None = None,
    base: np.ndarray | None = None,
    dims: int = 3,
    scale: tuple[float, float] = (0.01, 0.04),
) -> ProceduralTexture:
    """Random procedural texture (colours around ``base`` when given).

    Example:
        >>> tex = sample_texture(np.random.default_rng(0), "checker", dims=2)
        >>> tex(np.zeros((4, 2))).shape
        (4, 3)
    """
    kind = kind or str(rng.choice(["stripes", "checker", "noise", "wood"]))
    if base is None:
        color_a = rng.uniform(0.05, 0.8, 3)
    else:
        color_a = np.asarray(base, dtype=np.float64)
    color_b = np.clip(
        color_a * rng.uniform(0.2, 0.6) + rng.uniform(0.0, 0.5, 3) * (base is None),
        0.02,
        0.95,
    )
    direction = rng.normal(size=dims)
    return ProceduralTexture(
        kind,
        color_a.astype(np.float32),
        color_b.astype(np.float32),
        float(rng.uniform(*scale)),
        direction / np.linalg.norm(direction),
        rng.random((16, 16, 16)),
    )
