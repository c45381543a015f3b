r"""Square regions of interest (ROIs): boxes, zoom-in sampling, crops, intrinsics and coordinate maps.

One mapping ties everything here together. A square ROI with centre :math:`c = (c_x, c_y)` and side
:math:`S` (image pixels) is resampled to an :math:`s \times s` map; with OpenCV's convention (the centre of
pixel ``(u, v)`` is at the integer coordinates ``(u, v)``) the ROI pixel ``(i, j)`` has its centre at the
image point

.. math::  u = c_x + (i + 1/2 - s/2)\,S/s, \quad v = c_y + (j + 1/2 - s/2)\,S/s,

so the ROI spans exactly :math:`[c - S/2, c + S/2]` of the continuous image plane. Crops sample at these
points, :func:`roi_intrinsics` is the inverse affine map applied to ``K``, and :func:`coordinate_map`
reports them normalised.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from pppkit._checks import check_batch, check_floating, check_positive_int, check_shape
from pppkit.geometry.vectors import normalize_vectors

__all__ = [
    "bbox_to_roi",
    "dynamic_zoom_in",
    "roi_intrinsics",
    "roi_pixel_grid",
    "crop_roi",
    "crop_roi_masked",
    "crop_roi_coverage",
    "coordinate_map",
]


def _check_roi(roi_center: Tensor, roi_size: Tensor) -> int:
    check_floating(check_shape(roi_center, "roi_center", ("B", 2)), "roi_center")
    check_floating(check_shape(roi_size, "roi_size", ("B",)), "roi_size")
    return check_batch({"roi_center": roi_center, "roi_size": roi_size})


def bbox_to_roi(bbox: Tensor, padding: float = 1.5) -> tuple[Tensor, Tensor]:
    """Square ROI around ``xywh`` boxes: centre ``(x + w/2, y + h/2)``, side ``padding · max(w, h)``.

    Boxes are in pixel coordinates with pixel centres at integers, as BOP's ``bbox_obj``/``bbox_visib``
    (``x, y`` = min pixel, ``w, h`` = max − min), so the centre is the midpoint of the extreme pixels.

    Args:
        bbox: boxes ``(x, y, w, h)`` of shape :math:`(B, 4)`.
        padding: side of the square ROI relative to the longer box side (1.5 in the paper).

    Returns:
        ``roi_center`` of shape :math:`(B, 2)` and ``roi_size`` of shape :math:`(B,)`.

    Example:
        >>> bbox_to_roi(torch.tensor([[10.0, 20.0, 40.0, 20.0]]))
        (tensor([[30., 30.]]), tensor([60.]))
    """
    check_floating(check_shape(bbox, "bbox", ("B", 4)), "bbox")
    if padding <= 0:
        raise ValueError(f"padding must be > 0, got {padding}")
    center = bbox[:, :2] + 0.5 * bbox[:, 2:]
    size = padding * bbox[:, 2:].amax(dim=1)
    return center, size


def dynamic_zoom_in(
    bbox: Tensor,
    padding: float = 1.5,
    scale: tuple[float, float] = (0.75, 1.25),
    shift: float = 0.25,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, Tensor]:
    """Randomly jittered square ROIs for training (dynamic zoom-in of CDPN / GDR-Net).

    The box centre moves by ``U(-shift, shift) · (w, h)`` and the side is
    ``padding · max(w, h) · U(scale[0], scale[1])``, independently per box.

    Args:
        bbox: boxes ``(x, y, w, h)`` of shape :math:`(B, 4)`.
        padding: side of the square ROI relative to the longer box side.
        scale: range of the random scale factor.
        shift: largest centre shift as a fraction of the box width / height.
        generator: random generator (its device is used for sampling) for reproducible draws.

    Returns:
        ``roi_center`` of shape :math:`(B, 2)` and ``roi_size`` of shape :math:`(B,)`.

    Example:
        >>> g = torch.Generator().manual_seed(0)
        >>> center, size = dynamic_zoom_in(torch.tensor([[10.0, 20.0, 40.0, 20.0]]), generator=g)
        >>> bool(45.0 <= size.item() <= 75.0), center.shape
        (True, torch.Size([1, 2]))
    """
    check_floating(check_shape(bbox, "bbox", ("B", 4)), "bbox")
    low, high = float(scale[0]), float(scale[1])
    if not 0 < low <= high:
        raise ValueError(f"scale must satisfy 0 < scale[0] <= scale[1], got {scale}")
    if shift < 0:
        raise ValueError(f"shift must be >= 0, got {shift}")
    device = generator.device if generator is not None else bbox.device
    u = torch.rand(bbox.shape[0], 3, generator=generator, device=device, dtype=bbox.dtype).to(bbox.device)
    center, size = bbox_to_roi(bbox, padding)
    center = center + (2.0 * u[:, :2] - 1.0) * shift * bbox[:, 2:]
    size = size * (low + (high - low) * u[:, 2])
    return center, size


def roi_intrinsics(K: Tensor, roi_center: Tensor, roi_size: Tensor, out_size: int) -> Tensor:
    r"""Intrinsics of the ``out_size × out_size`` ROI map: :math:`K_{roi} = A K` with

    .. math::  A = \begin{pmatrix} r & 0 & s/2 - 1/2 - r c_x \\ 0 & r & s/2 - 1/2 - r c_y \\ 0 & 0 & 1 \end{pmatrix},
               \quad r = s / S,

    the inverse of the ROI pixel mapping of this module, so projecting with ``K_roi`` lands on the pixel
    of the crop made by :func:`crop_roi` (same pixel-centre convention).

    Args:
        K: full-image intrinsics of shape :math:`(B, 3, 3)`.
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        out_size: side ``s`` of the ROI map.

    Returns:
        ROI intrinsics of shape :math:`(B, 3, 3)`.

    Example:
        >>> K = torch.tensor([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]])
        >>> roi_intrinsics(K, torch.tensor([[320.0, 240.0]]), torch.tensor([128.0]), 64)
        tensor([[[250.0000,   0.0000,  31.5000],
                 [  0.0000, 250.0000,  31.5000],
                 [  0.0000,   0.0000,   1.0000]]])
    """
    check_shape(K, "K", ("B", 3, 3))
    _check_roi(roi_center, roi_size)
    check_positive_int(out_size, "out_size")
    check_batch({"K": K, "roi_center": roi_center})
    r = out_size / roi_size
    offset = 0.5 * out_size - 0.5 - r[:, None] * roi_center
    A = torch.zeros_like(K)
    A[:, 0, 0] = r
    A[:, 1, 1] = r
    A[:, :2, 2] = offset
    A[:, 2, 2] = 1.0
    return A @ K


def roi_pixel_grid(roi_center: Tensor, roi_size: Tensor, out_size: int) -> Tensor:
    """Image coordinates ``(u, v)`` of the centres of the ROI map's pixels (see the module docstring).

    Args:
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        out_size: side ``s`` of the ROI map.

    Returns:
        Coordinates of shape :math:`(B, 2, s, s)`; channel 0 is ``u`` (varies along the last dim), 1 is ``v``.

    Example:
        >>> roi_pixel_grid(torch.tensor([[10.0, 20.0]]), torch.tensor([4.0]), 2)[0, 0]
        tensor([[ 9., 11.],
                [ 9., 11.]])
    """
    _check_roi(roi_center, roi_size)
    check_positive_int(out_size, "out_size")
    steps = torch.arange(out_size, dtype=roi_size.dtype, device=roi_size.device) + 0.5 - 0.5 * out_size
    offsets = steps[None, :] * (roi_size / out_size)[:, None]  # (B, s)
    u = roi_center[:, 0, None, None] + offsets[:, None, :].expand(-1, out_size, -1)
    v = roi_center[:, 1, None, None] + offsets[:, :, None].expand(-1, -1, out_size)
    return torch.stack((u, v), dim=1)


def _sample(image: Tensor, grid_uv: Tensor, mode: str) -> Tensor:
    """``grid_sample`` at image pixel coordinates ``grid_uv`` (B, 2, s, s); zeros outside the image."""
    height, width = image.shape[-2:]
    # align_corners=False: normalised x = (2u + 1) / W - 1 puts pixel centre u at integer u.
    scale = grid_uv.new_tensor([2.0 / width, 2.0 / height])
    grid = (grid_uv.permute(0, 2, 3, 1) * scale + (scale / 2.0 - 1.0)).to(image.dtype)
    return F.grid_sample(image, grid, mode=mode, padding_mode="zeros", align_corners=False)


def crop_roi(image: Tensor, roi_center: Tensor, roi_size: Tensor, out_size: int, mode: str = "bilinear") -> Tensor:
    """Crop square ROIs and resample them to ``out_size × out_size`` (zeros outside the image).

    Samples at :func:`roi_pixel_grid` with ``F.grid_sample`` (``align_corners=False`` with the matching
    normalisation), so the crop is consistent with :func:`roi_intrinsics`. Use ``"nearest"`` for label
    maps (masks, ids) and ``"bilinear"`` for images; for NOCS / normals with a validity mask use
    :func:`crop_roi_masked`. Differentiable in ``image`` and (bilinear) in the ROI.

    Args:
        image: images of shape :math:`(B, C, H, W)`.
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        out_size: side of the output.
        mode: ``"bilinear"`` or ``"nearest"``.

    Returns:
        Crops of shape :math:`(B, C, s, s)`.

    Example:
        >>> image = torch.arange(16.0).reshape(1, 1, 4, 4)
        >>> crop_roi(image, torch.tensor([[1.5, 1.5]]), torch.tensor([2.0]), 2)
        tensor([[[[ 5.,  6.],
                  [ 9., 10.]]]])
    """
    check_floating(check_shape(image, "image", ("B", "C", "H", "W")), "image")
    _check_roi(roi_center, roi_size)
    check_batch({"image": image, "roi_center": roi_center})
    if mode not in ("bilinear", "nearest"):
        raise ValueError(f"mode must be 'bilinear' or 'nearest', got {mode!r}")
    return _sample(image, roi_pixel_grid(roi_center, roi_size, out_size), mode)


def crop_roi_masked(
    values: Tensor,
    valid: Tensor,
    roi_center: Tensor,
    roi_size: Tensor,
    out_size: int,
    *,
    normalize: bool = False,
) -> tuple[Tensor, Tensor]:
    """Crop a continuous map (NOCS, normals) using only its valid pixels.

    The output mask is the nearest-neighbour crop of ``valid``; where it is set, the value is the bilinear
    interpolation of ``values`` renormalised by the bilinear weight of the valid pixels (so background
    zeros never bleed into object borders); elsewhere it is 0. The nearest source pixel carries at least
    a quarter of the bilinear weight, so every valid output pixel has a positive normaliser.

    Args:
        values: maps of shape :math:`(B, C, H, W)`.
        valid: validity masks of shape :math:`(B, 1, H, W)` (bool or {0, 1}).
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        out_size: side of the output.
        normalize: rescale each valid output vector to unit length (for normal maps).

    Returns:
        ``values`` of shape :math:`(B, C, s, s)` and ``valid`` of shape :math:`(B, 1, s, s)` (dtype of values).

    Example:
        >>> values = torch.zeros(1, 1, 4, 4); values[..., 1:3, 1:3] = 7.0
        >>> center, size = torch.tensor([[1.25, 1.5]]), torch.tensor([2.0])
        >>> crop, ok = crop_roi_masked(values, values > 0, center, size, 2)
        >>> crop[0, 0, 0], ok[0, 0, 0]
        (tensor([7., 7.]), tensor([1., 1.]))
        >>> crop_roi(values, center, size, 2)[0, 0, 0]  # plain bilinear mixes in the background zeros
        tensor([5.2500, 7.0000])
    """
    check_floating(check_shape(values, "values", ("B", "C", "H", "W")), "values")
    check_shape(valid, "valid", (values.shape[0], 1, *values.shape[-2:]))
    _check_roi(roi_center, roi_size)
    check_batch({"values": values, "roi_center": roi_center})
    weight = valid.to(values.dtype)
    grid = roi_pixel_grid(roi_center, roi_size, out_size)
    summed = _sample(torch.cat((values * weight, weight), dim=1), grid, "bilinear")
    out_valid = _sample(weight, grid, "nearest") > 0.5
    norm = summed[:, -1:]
    out = torch.where(out_valid, summed[:, :-1] / norm.clamp_min(1e-6), torch.zeros_like(summed[:, :-1]))
    if normalize:
        out = normalize_vectors(out, dim=1)
    return out, out_valid.to(values.dtype)


def _cell_integrals(values: Tensor, valid: Tensor, roi_center: Tensor, roi_size: Tensor, out_size: int) -> Tensor:
    """Exact integrals (float64, pixel² units) of ``values · valid`` and ``valid`` over every ROI cell's footprint.

    Pixel ``(x, y)`` holds its value on the unit square around ``(x, y)``. The integral from the
    top-left is then exactly bilinear between the nodes of the summed-area table, so sampling it
    bilinearly at the cell corners and taking the box difference is exact for any sub-pixel,
    scaled footprint; beyond the arrays the maps count as 0 (border-clamped table). Returns
    ``(B, C + 1, s, s)``.
    """
    height, width = values.shape[-2:]
    steps = torch.arange(out_size + 1, dtype=torch.float64, device=values.device) - 0.5 * out_size
    edges = roi_center.to(torch.float64)[:, :, None] + steps * (roi_size.to(torch.float64) / out_size)[:, None, None]
    # only the pixels the footprints touch enter the table (a training window is larger than the ROI)
    lo = (edges.amin(dim=(0, 2)) - 0.5).floor().clamp_min(0).to(torch.int64).tolist()
    hi = (edges.amax(dim=(0, 2)) + 1.5).ceil().to(torch.int64).tolist()
    x0, y0 = min(lo[0], width - 1), min(lo[1], height - 1)
    x1, y1 = max(hi[0], x0 + 1), max(hi[1], y0 + 1)
    weight = valid[..., y0:y1, x0:x1].to(torch.float64)
    maps = torch.cat((values[..., y0:y1, x0:x1].to(torch.float64) * weight, weight), dim=1)
    edges = edges - edges.new_tensor([x0, y0])[None, :, None]
    height, width = maps.shape[-2:]
    # node (a, b) of the table sits at image point (b - 1/2, a - 1/2): the integral up to there
    table = F.pad(maps.cumsum(-1).cumsum(-2), (1, 0, 1, 0))
    gx = (2.0 * edges[:, 0] + 1.0) / width - 1.0  # align_corners=True over width + 1 nodes
    gy = (2.0 * edges[:, 1] + 1.0) / height - 1.0
    grid = torch.stack(torch.broadcast_tensors(gx[:, None, :], gy[:, :, None]), dim=-1)
    at = F.grid_sample(table, grid, mode="bilinear", padding_mode="border", align_corners=True)
    return at[..., 1:, 1:] - at[..., :-1, 1:] - at[..., 1:, :-1] + at[..., :-1, :-1]


def crop_roi_coverage(
    values: Tensor,
    valid: Tensor,
    roi_center: Tensor,
    roi_size: Tensor,
    out_size: int,
    *,
    normalize: bool = False,
) -> tuple[Tensor, Tensor]:
    r"""Area-weighted ROI targets: each cell's covered fraction of ``valid`` and the coverage-weighted mean of ``values``.

    Cell ``(i, j)`` of the ``s × s`` map covers the square of side :math:`S/s` around its centre
    (:func:`roi_pixel_grid`); with pixels as unit squares (pixel centres at integers) its coverage
    is :math:`|\text{cell} \cap \text{valid}| / (S/s)^2` and its value
    :math:`\int_{cell} v\,m \,/ \int_{cell} m`, computed exactly for any sub-pixel, scaled ROI
    from a summed-area table (no sampling error: float64 rounding only). A part thinner than a
    cell keeps its share (a stripe a third of a cell wide gives 1/3), where a nearest-neighbour
    crop (:func:`crop_roi_masked`) gives 0 or 1 by sub-pixel chance. Area outside the image counts
    as uncovered. Not differentiable in the ROI (targets).

    Args:
        values: maps of shape :math:`(B, C, H, W)`.
        valid: validity masks of shape :math:`(B, 1, H, W)` (bool or {0, 1}).
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        out_size: side of the output.
        normalize: rescale each covered output vector to unit length (for normal maps).

    Returns:
        ``values`` of shape :math:`(B, C, s, s)` (0 where nothing is covered) and the coverage of
        shape :math:`(B, 1, s, s)` in [0, 1], both in the dtype of ``values``.

    Example:
        >>> values = torch.zeros(1, 1, 4, 4); values[..., :, 1] = 7.0    # a one-pixel column
        >>> center, size = torch.tensor([[1.5, 1.5]]), torch.tensor([4.0])
        >>> mean, cover = crop_roi_coverage(values, values > 0, center, size, 2)  # 2x2-pixel cells
        >>> cover[0, 0], mean[0, 0]
        (tensor([[0.5000, 0.0000],
                [0.5000, 0.0000]]), tensor([[7., 0.],
                [7., 0.]]))
    """
    check_floating(check_shape(values, "values", ("B", "C", "H", "W")), "values")
    check_shape(valid, "valid", (values.shape[0], 1, *values.shape[-2:]))
    _check_roi(roi_center, roi_size)
    check_positive_int(out_size, "out_size")
    check_batch({"values": values, "roi_center": roi_center})
    sums = _cell_integrals(values, valid, roi_center, roi_size, out_size)
    covered = sums[:, -1:]
    area = (roi_size.to(torch.float64) / out_size)[:, None, None, None] ** 2
    # table differences leave ~1e-12 of rounding where nothing is covered: not an object cell
    hit = covered > 1e-9 * area
    mean = torch.where(hit, sums[:, :-1] / covered.clamp_min(1e-300), torch.zeros_like(sums[:, :-1]))
    if normalize:
        mean = normalize_vectors(mean, dim=1)
    coverage = torch.where(hit, covered / area, torch.zeros_like(covered)).clamp(0.0, 1.0)
    return mean.to(values.dtype), coverage.to(values.dtype)


def coordinate_map(
    roi_center: Tensor, roi_size: Tensor, out_size: int, image_size: tuple[int, int], relative: bool = False
) -> Tensor:
    """2D coordinate maps of the ROI pixels for Patch-PnP.

    Absolute (default): image-normalised coordinates ``((u + 0.5) / W, (v + 0.5) / H)`` of each ROI pixel
    centre, in (0, 1) inside the image (GDR-Net's ``coord_2d``), so the head sees where the ROI lies in
    the image. Relative: ``((u − c_x) / S, (v − c_y) / S)`` in (−0.5, 0.5), the units of SITE's δx, δy.

    Args:
        roi_center: ROI centres of shape :math:`(B, 2)`.
        roi_size: ROI sides of shape :math:`(B,)`.
        out_size: side ``s`` of the map.
        image_size: ``(H, W)`` of the full image.
        relative: ROI-relative coordinates instead of absolute ones.

    Returns:
        Coordinates of shape :math:`(B, 2, s, s)` (x then y).

    Example:
        >>> coordinate_map(torch.tensor([[1.5, 1.5]]), torch.tensor([4.0]), 2, (4, 4))[0, 0]
        tensor([[0.2500, 0.7500],
                [0.2500, 0.7500]])
    """
    _check_roi(roi_center, roi_size)
    if len(image_size) != 2 or min(int(image_size[0]), int(image_size[1])) <= 0:
        raise ValueError(f"image_size must be (H, W) with positive entries, got {image_size}")
    grid = roi_pixel_grid(roi_center, roi_size, out_size)
    if relative:
        return (grid - roi_center[:, :, None, None]) / roi_size[:, None, None, None]
    height, width = int(image_size[0]), int(image_size[1])
    size = grid.new_tensor([width, height])[None, :, None, None]
    return (grid + 0.5) / size
