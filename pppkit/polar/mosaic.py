"""Raw polarisation-sensor mosaics (Sony IMX250MZR/MYR-style) <-> full-resolution quadruplets.

``"mono"``: a 2×2 cell, row 0 = 90°, 45°; row 1 = 135°, 0°. ``"rgb"``: a 4×4 cell of 2×2 blocks, each
one colour with the four angles as in mono, blocks in RGGB Bayer order. Each angle's samples form a
half-resolution image (an RGGB Bayer image for "rgb", demosaiced with OpenCV); it is brought to full
resolution by bilinear interpolation on its own sample positions (exact on flat images).

Integer frames hold ``bits``-bit samples in an 8-bit (uint8) or 16-bit word (every other integer
dtype), either in the low bits (``align="low"``: values 0 … 2**bits − 1, e.g. Mono12/BayerRG12
unpacked) or in the high bits (``align="high"``: the sample shifted left by word − bits, as many
cameras and 16-bit PNG exports store 10- or 12-bit data).
"""

from __future__ import annotations

import cv2
import numpy as np
import torch
from torch import Tensor

__all__ = ["ALIGNS", "PATTERNS", "demosaic", "mosaic", "sensor_counts"]

PATTERNS = ("mono", "rgb")
ALIGNS = ("low", "high")

# (row, col) of each quadruplet angle (0, 45, 90, 135°) inside the 2×2 polariser cell
_ANGLE_OFFSETS = ((1, 1), (0, 1), (0, 0), (1, 0))
_BAYER_RGGB = getattr(cv2, "COLOR_BayerRGGB2RGB", cv2.COLOR_BayerBG2RGB)  # OpenCV 4 names it BG


def _check_pattern(pattern: str) -> int:
    if pattern not in PATTERNS:
        raise ValueError(f"pattern must be one of {PATTERNS}, got {pattern!r}")
    return 1 if pattern == "mono" else 3


def _index_maps(h: int, w: int, pattern: str, device: torch.device) -> tuple[Tensor, Tensor]:
    """Per-pixel angle index (0..3, quadruplet order) and colour index (0 = R, 1 = G, 2 = B)."""
    y = torch.arange(h, device=device).view(-1, 1)
    x = torch.arange(w, device=device).view(1, -1)
    cell_to_angle = torch.empty(2, 2, dtype=torch.long, device=device)
    for a, (i, j) in enumerate(_ANGLE_OFFSETS):
        cell_to_angle[i, j] = a
    angle = cell_to_angle[y % 2, x % 2]
    if pattern == "mono":
        return angle, torch.zeros_like(angle)
    rggb = torch.tensor([[0, 1], [1, 2]], device=device)
    return angle, rggb[(y // 2) % 2, (x // 2) % 2]


def _check_size(h: int, w: int, pattern: str, name: str) -> None:
    cell = 2 if pattern == "mono" else 4
    if h % cell or w % cell or h == 0 or w == 0:
        raise ValueError(f"{name} height and width must be positive multiples of {cell} for {pattern!r}, got {h}×{w}")


def mosaic(quad: Tensor, pattern: str) -> Tensor:
    """Sample a full-resolution quadruplet the way the sensor does (the inverse of demosaic).

    Args:
        quad: (B, 4, C, H, W) images at 0, 45, 90, 135°; C = 1 for "mono", 3 (RGB) for "rgb".
        pattern: "mono" or "rgb".

    Returns:
        (B, 1, H, W) raw frame, dtype of ``quad``.

    Example:
        >>> quad = torch.arange(4.0).view(1, 4, 1, 1, 1).expand(1, 4, 1, 2, 2)
        >>> mosaic(quad, "mono")[0, 0].tolist()  # 90°, 45° / 135°, 0°
        [[2.0, 1.0], [3.0, 0.0]]
    """
    channels = _check_pattern(pattern)
    if not isinstance(quad, Tensor):
        raise TypeError(f"quad must be a Tensor, got {type(quad).__name__}")
    if quad.ndim != 5 or quad.shape[1] != 4 or quad.shape[2] != channels:
        raise ValueError(f"quad must be (B, 4, {channels}, H, W) for {pattern!r}, got {tuple(quad.shape)}")
    h, w = quad.shape[-2:]
    _check_size(h, w, pattern, "quad")
    angle, colour = _index_maps(h, w, pattern, quad.device)
    y = torch.arange(h, device=quad.device).view(-1, 1).expand(h, w)
    x = torch.arange(w, device=quad.device).view(1, -1).expand(h, w)
    return quad[:, angle, colour, y, x].unsqueeze(1)


def _upsample(samples: Tensor, offset: int, dim: int) -> Tensor:
    """Linear interpolation along ``dim`` of samples at positions ``offset + 2k`` onto every
    position ``0 … 2n − 1``; a position with one sample beside it (the border) takes that sample."""
    dim = dim % samples.ndim
    n = samples.shape[dim]
    if offset == 0:  # s_0, (s_0 + s_1) / 2, s_1, …, s_{n-1}, s_{n-1}
        nxt = torch.cat((samples.narrow(dim, 1, n - 1), samples.narrow(dim, n - 1, 1)), dim)
        pair = (samples, (samples + nxt) / 2)
    else:  # s_0, s_0, (s_0 + s_1) / 2, s_1, …
        prev = torch.cat((samples.narrow(dim, 0, 1), samples.narrow(dim, 0, n - 1)), dim)
        pair = ((prev + samples) / 2, samples)
    return torch.stack(pair, dim + 1).flatten(dim, dim + 1)


def _fill_angles(half: Tensor) -> Tensor:
    """(B, 4, C, H/2, W/2) samples of each angle → (B, 4, C, H, W), bilinear on each angle's own grid."""
    full = [_upsample(_upsample(half[:, a], j, -1), i, -2) for a, (i, j) in enumerate(_ANGLE_OFFSETS)]
    return torch.stack(full, 1)


def _word_bits(dtype: torch.dtype) -> int:
    return 8 if dtype == torch.uint8 else 16


def _sample_word(raw: Tensor, bits: int | None, align: str) -> tuple[Tensor, int]:
    """Integer ``raw`` checked against its stated sample depth → (int32 words, right shift).

    ``bits=None`` takes the whole word for uint8 / uint16 and the values as they are for wider
    integer dtypes (then only their sign is checked).
    """
    if align not in ALIGNS:
        raise ValueError(f"align must be one of {ALIGNS}, got {align!r}")
    word = _word_bits(raw.dtype)
    words = raw.to(torch.int32)  # uint16 has no min/max kernels in torch
    lo, hi = (int(words.min()), int(words.max())) if words.numel() else (0, 0)
    if bits is None:
        if raw.dtype in (torch.uint8, torch.uint16):
            return words, 0
        if lo < 0:
            raise ValueError(f"raw values must be non-negative, got a minimum of {lo}")
        return (raw.to(torch.int64) if hi > 2**31 - 1 else words), 0
    if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= word:
        raise ValueError(f"bits must be an int in [1, {word}] for {raw.dtype} raw (a {word}-bit word), got {bits!r}")
    limit = 2**bits - 1 if align == "low" else 2**word - 1
    if lo < 0 or hi > limit:
        hint = (
            " (are the bits in the high part of the word? align='high')" if align == "low" and hi <= 2**word - 1 else ""
        )
        raise ValueError(
            f"raw values must lie in [0, {limit}] for bits={bits}, align={align!r}; got [{lo}, {hi}]{hint}"
        )
    return words, (word - bits if align == "high" else 0)


def sensor_counts(raw: Tensor, bits: int | None = None, align: str = "low") -> Tensor:
    """Integer sensor values → float32 counts of a ``bits``-bit sample (0 … 2**bits − 1).

    Args:
        raw: integer tensor of any shape (uint8, uint16, int16, int32, int64).
        bits: significant bits per sample (e.g. 12); None = the whole word for uint8 / uint16,
            the values as they are for wider dtypes.
        align: ``"low"`` (sample in the low bits) or ``"high"`` (shifted to the top of the 8-bit
            word for uint8, the 16-bit word otherwise); high-aligned words are divided by
            2**(word − bits), so low padding bits that are not zero stay as a fraction.

    Returns:
        float32 tensor of ``raw``'s shape.

    Raises:
        ValueError: a value outside what ``bits`` and ``align`` allow, ``bits`` beyond the word.

    Example:
        >>> sensor_counts(torch.tensor([0, 16, 65520], dtype=torch.int32).to(torch.uint16), bits=12, align="high").tolist()
        [0.0, 1.0, 4095.0]
    """
    if not isinstance(raw, Tensor):
        raise TypeError(f"raw must be a Tensor, got {type(raw).__name__}")
    if raw.is_floating_point() or raw.is_complex() or raw.dtype == torch.bool:
        raise TypeError(f"raw must be an integer tensor, got {raw.dtype}")
    words, shift = _sample_word(raw, bits, align)
    return words.to(torch.float32) / float(2**shift)


def demosaic(raw: Tensor, pattern: str, *, bits: int | None = None, align: str = "low") -> Tensor:
    """Full-resolution quadruplet from a raw polarisation-sensor frame.

    Args:
        raw: (B, 1, H, W) or (B, H, W) raw frame. "mono": any real dtype; "rgb": integer
            (uint8, uint16, or int16/int32/int64 in [0, 65535]), as OpenCV's Bayer demosaicing
            requires. H and W multiples of 2 (mono) or 4 (rgb).
        pattern: "mono" or "rgb".
        bits: for integer ``raw``, significant bits per sample (8, 10, 12, 16, ...); None = the
            whole word for uint8 / uint16 (the values as they are for wider dtypes). Not for float.
        align: where the ``bits`` sit in the word (8-bit for uint8, 16-bit otherwise): ``"low"``
            (values 0 … 2**bits − 1) or ``"high"`` (shifted left by word − bits).

    Returns:
        (B, 4, C, H, W) images at 0, 45, 90, 135°, C = 1 (mono) or 3 (RGB); for integer input
        float32 counts of the ``bits``-bit sample (see :func:`sensor_counts`: a full-scale pixel
        is 2**bits − 1), for floating input the input dtype and units.

    Raises:
        ValueError: a wrong shape, pattern, ``align``, or a value outside what ``bits``/``align`` allow.
        TypeError: float ``raw`` with ``pattern="rgb"`` or with ``bits``; complex or bool ``raw``.

    Example:
        >>> raw = torch.tensor([[[2.0, 1.0], [3.0, 0.0]]]).repeat(1, 2, 2)
        >>> demosaic(raw, "mono")[0, :, 0, 1, 1].tolist()
        [0.0, 1.0, 2.0, 3.0]
        >>> raw16 = (torch.tensor([[[2, 1], [3, 0]]]).repeat(1, 2, 2) * 16).to(torch.uint16)  # 12 bits, high
        >>> demosaic(raw16, "mono", bits=12, align="high")[0, :, 0, 1, 1].tolist()
        [0.0, 1.0, 2.0, 3.0]
    """
    _check_pattern(pattern)
    if not isinstance(raw, Tensor):
        raise TypeError(f"raw must be a Tensor, got {type(raw).__name__}")
    if raw.ndim == 4 and raw.shape[1] == 1:
        raw = raw[:, 0]
    if raw.ndim != 3:
        raise ValueError(f"raw must be (B, 1, H, W) or (B, H, W), got {tuple(raw.shape)}")
    if raw.is_complex() or raw.dtype == torch.bool:
        raise TypeError(f"raw must be real-valued, got {raw.dtype}")
    if raw.is_floating_point() and (bits is not None or align != "low"):
        raise TypeError(
            f"bits and align describe integer raw frames, got {raw.dtype} raw with bits={bits!r}, align={align!r}"
        )
    _check_size(*raw.shape[-2:], pattern, "raw")
    if pattern == "mono":
        values = raw if raw.is_floating_point() else sensor_counts(raw, bits, align)
        half = torch.stack([values[:, i::2, j::2] for i, j in _ANGLE_OFFSETS], 1).unsqueeze(2)  # (B, 4, 1, H/2, W/2)
    else:
        half = _bayer_per_angle(raw, bits, align)  # (B, 4, 3, H/2, W/2) float32 counts
    return _fill_angles(half)


def _bayer_per_angle(raw: Tensor, bits: int | None, align: str) -> Tensor:
    """(B, 4, 3, H/2, W/2) RGB of each angle's half-resolution RGGB image, through OpenCV."""
    if raw.is_floating_point():
        raise TypeError(
            f"'rgb' demosaic needs 8- or 16-bit integer raw values (OpenCV Bayer), got {raw.dtype}; "
            "quantise first, e.g. (raw * 65535).round().to(torch.int32)"
        )
    words, shift = _sample_word(raw, bits, align)
    if raw.dtype == torch.uint8:
        frame = words.cpu().numpy().astype(np.uint8)
    else:
        hi = int(words.max()) if words.numel() else 0
        if hi > 65535:
            raise ValueError(
                f"'rgb' raw values must lie in [0, 65535] (OpenCV Bayer is 16-bit at most), got a maximum of {hi}"
            )
        frame = words.cpu().numpy().astype(np.uint16)
    b, h, w = frame.shape
    out = np.zeros((b, 4, h // 2, w // 2, 3), dtype=np.float32)
    for k in range(b):
        for a, (i, j) in enumerate(_ANGLE_OFFSETS):
            # OpenCV's bilinear Bayer overwrites its 1-px border (native samples included); a
            # 2-px mirror (even, so the RGGB phase is kept) makes the border interior
            sub = cv2.copyMakeBorder(np.ascontiguousarray(frame[k, i::2, j::2]), 2, 2, 2, 2, cv2.BORDER_REFLECT_101)
            out[k, a] = cv2.cvtColor(sub, _BAYER_RGGB)[2:-2, 2:-2]
    # high-aligned words go through OpenCV unshifted (its rounding then costs a fraction of a count)
    counts = torch.from_numpy(out) / float(2**shift)
    return counts.to(raw.device).permute(0, 1, 4, 2, 3)
