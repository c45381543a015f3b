"""Photometric augmentation of polarisation quadruplets that keeps the polarisation physics.

The Stokes vector of a colour channel is linear in its four polariser images, so scaling the four
images of a channel by one common factor scales ``S0, S1, S2`` together: DOLP and AOLP stay
exactly what they were. :class:`PhotometricAugment` therefore draws one exposure gain per sample
and one white-balance gain per colour channel, and applies them identically to the 0, 45, 90 and
135 degree images; it then adds sensor noise (shot noise growing with the signal, read noise),
clips at full scale (1) and optionally quantises. A per-image colour jitter, as in the authors'
training code, would change the fitted Stokes vector itself (see ``docs/simulator.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import Tensor, nn

__all__ = ["AUGMENT_KEYS", "PhotometricAugment", "add_sensor_noise"]

AUGMENT_KEYS = ("prob", "gain", "white_balance", "shot_noise", "read_noise", "bits")


def _draw(shape: tuple[int, ...], like: Tensor, generator: torch.Generator | None, normal: bool = False) -> Tensor:
    """Uniform [0, 1) (or standard normal) draws on the generator's device, as ``like``'s device and dtype."""
    device = generator.device if generator is not None else like.device
    fn = torch.randn if normal else torch.rand
    return fn(shape, generator=generator, device=device, dtype=like.dtype).to(like.device)


def add_sensor_noise(
    image: Tensor,
    shot_noise: float,
    read_noise: float,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Add shot and read noise (Gaussian approximation) to linear images of full scale 1.

    Each value ``x`` becomes ``x + sqrt(shot_noise · max(x, 0) + read_noise²) · z`` with
    ``z ~ N(0, 1)`` drawn independently per value: mean ``x``, variance
    ``shot_noise · x + read_noise²``. For a sensor of ``F`` electrons at full scale and ``r``
    electrons read noise, ``shot_noise = 1 / F`` and ``read_noise = r / F``.

    Args:
        image: ``(*)`` linear intensities (any shape), full scale 1.
        shot_noise: shot-noise variance per unit of signal (>= 0).
        read_noise: read-noise standard deviation (>= 0).
        generator: source of the noise (default: the global generator of ``image``'s device).

    Returns:
        ``(*)`` noisy intensities (not clipped), same device and dtype.

    Example:
        >>> x = torch.full((4, 3, 8, 8), 0.5)
        >>> y = add_sensor_noise(x, 1e-4, 1e-3, torch.Generator().manual_seed(0))
        >>> y.shape, bool((y - x).abs().max() < 0.05)
        (torch.Size([4, 3, 8, 8]), True)
    """
    if shot_noise < 0:
        raise ValueError(f"shot_noise must be >= 0, got {shot_noise}")
    if read_noise < 0:
        raise ValueError(f"read_noise must be >= 0, got {read_noise}")
    sigma = torch.sqrt(image.clamp_min(0.0) * shot_noise + read_noise**2)
    return image + sigma * _draw(tuple(image.shape), image, generator, normal=True)


def _range(name: str, value: Any) -> tuple[float, float]:
    if (
        not isinstance(value, Sequence)
        or isinstance(value, str)
        or len(value) != 2
        or not 0 < float(value[0]) <= float(value[1])
    ):
        raise ValueError(f"{name} must be (low, high) with 0 < low <= high, got {value!r}")
    return float(value[0]), float(value[1])


def _non_negative(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
        raise ValueError(f"{name} must be a number >= 0, got {value!r}")
    return float(value)


class PhotometricAugment(nn.Module):
    """Common exposure gain, white balance and sensor noise for polarisation quadruplets.

    Per sample: a gain ``g`` drawn log-uniformly from ``gain``; per colour channel ``c`` a
    white-balance factor ``w_c = exp(u_c - mean(u))`` with ``u_c ~ U(-white_balance,
    white_balance)`` (geometric mean 1, so the exposure stays ``g``); the four polariser images
    of the sample are all multiplied by ``g · w_c``, so DOLP and AOLP are unchanged. Then
    :func:`add_sensor_noise` (independent per pixel and image, as on a sensor), clipping to
    ``[0, 1]`` and, with ``bits > 0``, quantisation to ``2**bits - 1`` levels. Each sample is
    augmented with probability ``prob`` and otherwise returned unchanged. The input is never
    modified in place; everything is drawn from the ``generator`` given to :meth:`forward`.

    Args:
        gain: ``(low, high)`` range of the exposure gain, ``0 < low <= high``; ``(1, 1)`` keeps it.
        white_balance: half-range of the per-channel log gain (>= 0; 0.1 is about ±10 %).
        shot_noise: shot-noise variance per unit of signal (>= 0; ``1 / full_well``, the
            simulator's default sensor is 1e-4).
        read_noise: read-noise standard deviation in full-scale units (>= 0).
        bits: quantisation after noise, 0 (none) to 16.
        prob: probability that a sample is augmented, in [0, 1].

    Example:
        >>> aug = PhotometricAugment.from_any({"gain": [0.7, 1.4], "white_balance": 0.1})
        >>> quad = torch.rand(2, 4, 3, 16, 16) * 0.5
        >>> out = aug(quad, torch.Generator().manual_seed(0))
        >>> ratio = out / quad  # one factor per sample and channel, the same for the four images
        >>> out.shape, bool(torch.allclose(ratio, ratio[:, :1, :, :1, :1], rtol=1e-5))
        (torch.Size([2, 4, 3, 16, 16]), True)
    """

    def __init__(
        self,
        gain: Sequence[float] = (1.0, 1.0),
        white_balance: float = 0.0,
        shot_noise: float = 0.0,
        read_noise: float = 0.0,
        bits: int = 0,
        prob: float = 1.0,
    ) -> None:
        super().__init__()
        self.gain = _range("gain", gain)
        self.white_balance = _non_negative("white_balance", white_balance)
        self.shot_noise = _non_negative("shot_noise", shot_noise)
        self.read_noise = _non_negative("read_noise", read_noise)
        if isinstance(bits, bool) or not isinstance(bits, int) or not 0 <= bits <= 16:
            raise ValueError(f"bits must be an integer in [0, 16], got {bits!r}")
        self.bits = bits
        prob = _non_negative("prob", prob)
        if prob > 1:
            raise ValueError(f"prob must be in [0, 1], got {prob!r}")
        self.prob = prob

    @classmethod
    def from_any(cls, config: PhotometricAugment | Mapping[str, Any] | None) -> PhotometricAugment | None:
        """From a config mapping (keys :data:`AUGMENT_KEYS`), an instance, or ``None`` (no augmentation).

        Example:
            >>> PhotometricAugment.from_any({"gain": [0.8, 1.2], "read_noise": 0.002}).gain
            (0.8, 1.2)
            >>> PhotometricAugment.from_any(None) is None
            True
        """
        if config is None or isinstance(config, PhotometricAugment):
            return config
        if not isinstance(config, Mapping):
            raise TypeError(f"augment must be a mapping, a PhotometricAugment or None, got {type(config).__name__}")
        unknown = sorted(set(config) - set(AUGMENT_KEYS))
        if unknown:
            raise ValueError(f"unknown augment key {unknown[0]!r}; the keys are {AUGMENT_KEYS}")
        return cls(**config)

    def extra_repr(self) -> str:
        return ", ".join(f"{k}={getattr(self, k)!r}" for k in AUGMENT_KEYS)

    def channel_gains(self, batch: int, channels: int, like: Tensor, generator: torch.Generator | None) -> Tensor:
        """Draw the factors ``g · w_c`` of ``batch`` samples: ``(batch, channels)``, ``like``'s device and dtype.

        Example:
            >>> aug = PhotometricAugment(gain=(2.0, 2.0), white_balance=0.2)
            >>> k = aug.channel_gains(5, 3, torch.zeros(()), torch.Generator().manual_seed(0))
            >>> k.shape, bool(torch.allclose(k.log().mean(1).exp(), torch.full((5,), 2.0)))
            (torch.Size([5, 3]), True)
        """
        lo, hi = (math.log(g) for g in self.gain)
        log_g = lo + (hi - lo) * _draw((batch, 1), like, generator)
        u = (2 * _draw((batch, channels), like, generator) - 1) * self.white_balance
        return torch.exp(log_g + u - u.mean(dim=1, keepdim=True))

    def forward(self, quad: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Augment one quadruplet ``(4, C, H, W)`` or a batch ``(B, 4, C, H, W)`` (linear, full scale 1).

        Args:
            quad: polarisation images in angle order 0, 45, 90, 135 degrees.
            generator: source of every draw (default: the global generator of ``quad``'s device).

        Returns:
            The augmented images, same shape, device and dtype.
        """
        if not isinstance(quad, Tensor) or not quad.is_floating_point():
            raise TypeError(f"quad must be a floating-point tensor, got {type(quad).__name__}")
        if quad.ndim not in (4, 5) or quad.shape[-4] != 4:
            raise ValueError(f"quad must be (4, C, H, W) or (B, 4, C, H, W), got {tuple(quad.shape)}")
        x = quad if quad.ndim == 5 else quad[None]
        B, _, C = x.shape[:3]
        apply = _draw((B,), x, generator) < self.prob
        out = x * self.channel_gains(B, C, x, generator)[:, None, :, None, None]
        if self.shot_noise > 0 or self.read_noise > 0:
            out = add_sensor_noise(out, self.shot_noise, self.read_noise, generator)
        out = out.clamp(0.0, 1.0)
        if self.bits:
            levels = float(2**self.bits - 1)
            out = torch.round(out * levels) / levels
        out = torch.where(apply[:, None, None, None, None], out, x)
        return out if quad.ndim == 5 else out[0]
