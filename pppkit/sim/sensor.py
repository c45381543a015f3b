"""Sensor model of the simulator: auto exposure, shot and read noise, saturation, quantisation, mosaic."""

from __future__ import annotations

import functools

import numpy as np
import torch
from torch import Tensor

__all__ = ["auto_exposure_gain", "expose", "mosaic_raw"]


@functools.lru_cache(maxsize=1)
def _gaussian_table() -> np.ndarray:
    """Standard normal quantiles at (k + 0.5) / 65536: 16 random bits -> one Gaussian draw (|z| < 4.3)."""
    from scipy.special import ndtri

    return ndtri((np.arange(65536) + 0.5) / 65536).astype(np.float32)


def auto_exposure_gain(stokes: Tensor, exposure: float) -> float:
    """Gain that brings the 99th percentile of the unpolarised intensity to ``exposure`` of full scale.

    Args:
        stokes: ``(1, 3, C, H, W)`` Stokes image.
        exposure: fraction of full scale.

    Returns:
        The gain (metered on a 1/4 subsample of the channel mean of ``S0 / 2``).
    """
    s0_half = stokes[0, 0, :, ::2, ::2].numpy().mean(axis=0) * 0.5
    return exposure / max(float(np.percentile(s0_half, 99.0)), 1e-6)


def expose(
    quad: np.ndarray,
    gain: float,
    rng: np.random.Generator,
    *,
    bits: int,
    noise: bool,
    full_well: float,
    read_noise: float,
) -> np.ndarray:
    """Sensor output of linear radiance: gain, shot + read noise, saturation and quantisation (in place).

    Args:
        quad: ``(4, C, H, W)`` float32 polarised radiance; overwritten with the output.
        gain: exposure gain (:func:`auto_exposure_gain`).
        rng: the noise generator (16 random bits per value).
        bits: 8 or 16 (output ``q / (2**bits - 1)``), or 0 for float output in [0, 1].
        noise: whether to add noise.
        full_well: electrons at full scale (sets the shot noise); read_noise: electrons.

    Returns:
        ``quad``, in [0, 1].
    """
    levels = float(2**bits - 1) if bits else 1.0
    # in output levels x: electrons e = x * full_well / levels, and the shot + read noise
    # sigma_e = sqrt(e + read^2) (Gaussian approximation) is sqrt(x * a + (read * a)^2) levels
    a = np.float32(levels / full_well)
    b = np.float32((read_noise * levels / full_well) ** 2)
    draws = None
    if noise:  # 16 random bits per value, 4 per raw 64-bit draw (2x faster than integers())
        raw_bits = rng.bit_generator.random_raw(-(-quad.size // 4))
        draws = raw_bits.view(np.uint16)[: quad.size].reshape(quad.shape)
    table = _gaussian_table()
    for k in range(len(quad)):  # one polarised image at a time: stays in cache
        img = quad[k]
        img *= np.float32(gain * levels)
        if noise:
            sigma = img * a
            np.maximum(sigma, 0.0, out=sigma)  # rounding can leave -1e-7 radiance
            sigma += b
            np.sqrt(sigma, out=sigma)
            noise_k = np.take(table, draws[k])
            noise_k *= sigma
            img += noise_k
        np.clip(img, 0.0, levels, out=img)  # saturation
        if bits:
            np.rint(img, out=img)
            img /= np.float32(levels)
    return quad


def mosaic_raw(quad: np.ndarray, pattern: str) -> np.ndarray:
    """``(H, W)`` raw mosaic of a ``(4, C, H, W)`` quadruplet (:func:`pppkit.polar.mosaic`)."""
    from pppkit.polar import mosaic

    return mosaic(torch.from_numpy(quad)[None], pattern)[0, 0].numpy()
