"""On-disk dataset layout (the authors' PPP-Net layout + BOP extras): folder names, image reading and writing, encodings.

```
root/
  models/models_info.json            BOP form (mm), + "name", "eta", "material" per object
  models/obj_{obj_id:06d}.ply        meshes in mm (BOP convention)
  fingerprint.json                   what rendered it (pppkit.data.fingerprint): checked before reuse
  split.json                         {"train": {name: [im_id, ...]}, "val": {...}, "test": {...}, ...}
  <name>/                            one folder per object (scene_id = obj_id)
    pol/{im_id:06d}_{0,45,90,135}.png    RGB, 8 or 16 bit, linear radiance
    mask/{im_id:06d}.png                 full mask (8 bit, 0/255)
    mask_visib/{im_id:06d}.png           visible mask (8 bit, 0/255)
    gt_normals_visib/{im_id:06d}.png     16-bit RGB, (n + 1) / 2 * 65535, 0 outside the mask
    gt_nocs_visib/{im_id:06d}.png        16-bit RGB, nocs * 65535, 0 outside the mask
    depth/{im_id:06d}.png                16-bit depth, mm = value * depth_scale (BOP)
    scene_gt.json (metres), scene_gt_info.json, scene_camera.json
    .frames/{im_id:06d}.json             per-frame record; written last = the frame is complete
```

:mod:`pppkit.data.writer` renders datasets into it, :mod:`pppkit.data.reader` reads them back and
:mod:`pppkit.data.splits` holds the split rules.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pppkit._errors import MissingFileError
from pppkit.io.atomic import atomic_path

__all__ = [
    "ANGLE_SUFFIXES",
    "DEPTH_DIR",
    "DEPTH_SCALE",
    "FRAME_DIRS",
    "MASK_DIR",
    "MASK_VISIB_DIR",
    "NOCS_DIR",
    "NORMALS_DIR",
    "POL_DIR",
    "RECORDS_DIR",
    "decode_nocs",
    "decode_normals",
    "encode_nocs",
    "encode_normals",
    "read_image",
    "write_json_atomic",
    "write_png",
]

ANGLE_SUFFIXES = ("0", "45", "90", "135")
POL_DIR, MASK_DIR, MASK_VISIB_DIR = "pol", "mask", "mask_visib"
NORMALS_DIR, NOCS_DIR, DEPTH_DIR = "gt_normals_visib", "gt_nocs_visib", "depth"
RECORDS_DIR = ".frames"  # per-frame records, written last: a frame is complete when its record exists
FRAME_DIRS = (POL_DIR, MASK_DIR, MASK_VISIB_DIR, NORMALS_DIR, NOCS_DIR, DEPTH_DIR, RECORDS_DIR)
DEPTH_SCALE = 0.1  # mm per depth unit (BOP convention: depth_mm = value * depth_scale)
# PNG settings, measured on 612x512 frames with OpenCV 5: its default (zlib level 1, RLE
# strategy) is the fastest and smallest for masks, normals, NOCS and depth; the noisy polarised
# images gain nothing from matching, and Huffman-only coding writes them ~12 % faster at the same
# size. (Setting IMWRITE_PNG_COMPRESSION would switch to zlib's default strategy: 2-4x slower.)
_PNG_NOISY = (cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY)


def read_image(path: str | Path) -> np.ndarray:
    """Read a PNG unchanged (8 or 16 bit); colour images come back RGB ``(H, W, 3)``.

    Raises:
        FileNotFoundError: the file does not exist (message names it).
        ValueError: the file cannot be decoded (corrupt / not an image), or it decodes to floats
            with NaN or infinite pixels (names the file, how many and the first one).
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: file not found")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: cannot decode image (corrupt or not a PNG)")
    if img.dtype.kind == "f" and not np.isfinite(img).all():
        bad = ~np.isfinite(img).reshape(img.shape[0], img.shape[1], -1).all(-1)
        y, x = np.argwhere(bad)[0]
        raise ValueError(
            f"{path}: {int(bad.sum())} pixels are NaN or infinite (the first at row {y}, column {x}); "
            "fix or remove this frame: non-finite pixels would turn the whole batch's training NaN"
        )
    if img.ndim == 3:
        img = img[..., 2::-1] if img.shape[2] >= 3 else img
    return np.ascontiguousarray(img)


def write_png(path: Path, img: np.ndarray, params: Sequence[int] = ()) -> None:
    """Write atomically (temp file + rename); ``img`` gray ``(H, W)`` or ``(H, W, 3)`` in OpenCV's BGR order."""
    with atomic_path(path, ".tmp.png") as tmp:
        if not cv2.imwrite(str(tmp), img, list(params)):
            raise OSError(f"{path}: cannot write image")


def write_json_atomic(path: Path, data: Any, indent: int | None = None) -> None:
    """Write ``data`` as JSON atomically (temp file + rename)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=indent))


def _quantise_hwc(
    chw: np.ndarray,
    scale: float,
    offset: float,
    maxval: int,
    dtype: type,
    *,
    bgr: bool,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """``round(clip(x * scale + offset, 0, maxval))`` of ``(3, H, W)`` as contiguous ``(H, W, 3)`` integers.

    Quantised channel-first (contiguous, vectorised) and interleaved by ``cv2.merge``, ~2x faster
    than a strided transpose. ``bgr`` reverses the channels (OpenCV's order); rounding is half up;
    ``mask`` ``(H, W)`` zeroes the pixels outside it.
    """
    q = chw * np.float32(scale)
    q += np.float32(offset + 0.5)
    np.clip(q, 0.0, np.float32(maxval + 0.499), out=q)  # the truncation below rounds
    enc = q.astype(dtype)
    if mask is not None:
        enc *= mask
    return cv2.merge(list(enc[::-1] if bgr else enc))


def encode_normals(normals: np.ndarray, mask: np.ndarray, *, bgr: bool = False) -> np.ndarray:
    """Unit normals ``(3, H, W)`` -> uint16 RGB ``(H, W, 3)`` as ``(n + 1) / 2 * 65535``; 0 outside ``mask``.

    ``bgr`` gives the channels in OpenCV's order (to write with ``cv2.imwrite``).

    Example:
        >>> n = np.zeros((3, 1, 2), np.float32); n[2] = -1.0
        >>> encode_normals(n, np.array([[True, False]]))[0].tolist()
        [[32768, 32768, 0], [0, 0, 0]]
    """
    # the clip to [0, 65535] is the clip of n to [-1, 1]
    return _quantise_hwc(normals, 32767.5, 32767.5, 65535, np.uint16, bgr=bgr, mask=mask)


def decode_normals(img: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_normals` (8- or 16-bit) -> float32 ``(3, H, W)``, renormalised; 0 where the pixel is 0."""
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    # channel-first and channel by channel: the same values as a norm over the last axis, ~5x faster
    chw = np.ascontiguousarray(img.transpose(2, 0, 1))
    n = chw.astype(np.float32) / scale * 2.0 - 1.0
    norm = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    valid = (chw[0] | chw[1] | chw[2]) > 0
    return np.where(valid, n / np.maximum(norm, 1e-12), 0.0).astype(np.float32)


def encode_nocs(nocs: np.ndarray, mask: np.ndarray, *, bgr: bool = False) -> np.ndarray:
    """NOCS ``(3, H, W)`` in [0, 1] -> uint16 RGB ``(H, W, 3)``; 0 outside ``mask`` (``bgr``: OpenCV's order)."""
    return _quantise_hwc(nocs, 65535.0, 0.0, 65535, np.uint16, bgr=bgr, mask=mask)


def decode_nocs(img: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_nocs` (8- or 16-bit) -> float32 ``(3, H, W)`` in [0, 1]."""
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    return (img.astype(np.float32) / scale).transpose(2, 0, 1).copy()
