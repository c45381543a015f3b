"""Evaluation pictures: 3D box overlays (predicted blue, GT green) and an input/priors/prediction sheet."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import Tensor

from pppkit.geometry import project_points, transform_points

__all__ = [
    "save_figure",
    "SHEET_COLOUR_BARS",
    "box_corners",
    "draw_box_overlay",
    "grid_figure",
    "normals_to_rgb",
    "overlay_title",
    "project_box",
    "save_overlays",
    "save_sheet",
    "to_display",
]

# Box edges as index pairs into the corners of :func:`box_corners`.
_EDGES = ((0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (2, 6), (3, 7))
GT_COLOUR = (0, 200, 0)  # RGB green
PRED_COLOUR = (30, 90, 255)  # RGB blue


def box_corners(extents: Tensor) -> Tensor:
    """Eight corners of the model's tight box, centred at the model origin (the NOCS convention).

    Args:
        extents: :math:`(B, 3)` box size in metres.

    Returns:
        :math:`(B, 8, 3)` corners; corner ``i`` has coordinate ``±extent/2`` with the signs of the bits
        of ``i`` (x = bit 2, y = bit 1, z = bit 0).

    Example:
        >>> box_corners(torch.tensor([[2.0, 4.0, 6.0]]))[0, [0, 7]]
        tensor([[-1., -2., -3.],
                [ 1.,  2.,  3.]])
    """
    if extents.dim() != 2 or extents.shape[-1] != 3:
        raise ValueError(f"extents: expected (B, 3), got {tuple(extents.shape)}")
    bits = torch.tensor(
        [[(i >> 2) & 1, (i >> 1) & 1, i & 1] for i in range(8)], dtype=extents.dtype, device=extents.device
    )
    return (bits - 0.5)[None] * extents[:, None, :]


def project_box(R: Tensor, t: Tensor, extents: Tensor, K: Tensor) -> Tensor:
    """Project the model box with pose ``(R, t)`` and intrinsics ``K``.

    Args:
        R: :math:`(B, 3, 3)` rotation model → camera.
        t: :math:`(B, 3)` translation, metres.
        extents: :math:`(B, 3)`.
        K: :math:`(B, 3, 3)`.

    Returns:
        :math:`(B, 8, 2)` pixel coordinates (NaN where a corner is behind the camera or the pose is NaN).

    Example:
        >>> K = torch.tensor([[[100.0, 0, 50], [0, 100.0, 50], [0, 0, 1]]])
        >>> uv = project_box(torch.eye(3)[None], torch.tensor([[0.0, 0, 1]]), torch.tensor([[0.2, 0.2, 0.2]]), K)
        >>> uv[0, 7]
        tensor([59.0909, 59.0909])
    """
    uv, in_front = project_points(transform_points(R, t, box_corners(extents)), K, eps=1e-9)
    return torch.where(in_front[..., None], uv, torch.full_like(uv, float("nan")))


#: Nearest depth (metres) a box edge is drawn at: the part of an edge behind it is cut off.
NEAR = 1e-3


def _clip_segment(p: np.ndarray, q: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of the 2D segment ``p``-``q`` inside the image ``[0, width - 1] x [0, height - 1]`` (Liang-Barsky), or None."""
    lo, hi = 0.0, 1.0
    d = q - p
    for delta, start, limit in ((d[0], p[0], width - 1.0), (d[1], p[1], height - 1.0)):
        for num, den in ((start, -delta), (limit - start, delta)):  # start + s delta >= 0, <= limit
            if den == 0:
                if num < 0:
                    return None
                continue
            r = num / den
            if den < 0:
                lo = max(lo, r)
            else:
                hi = min(hi, r)
    return (p + lo * d, p + hi * d) if lo <= hi else None


def _draw_box(image: np.ndarray, X: np.ndarray, K: np.ndarray, colour: tuple[int, int, int], thickness: int) -> str:
    """Draw the box with camera-frame corners ``X (8, 3)``, each edge cut at :data:`NEAR` and clipped to the image.

    Returns ``"inside"`` (all of it drawn), ``"clipped"`` (part of it outside the image or behind
    the camera) or ``"outside"`` (none of it in the image).
    """
    h, w = image.shape[:2]
    drawn, whole = 0, True
    for a, b in _EDGES:
        A, B = X[a], X[b]
        if A[2] < NEAR and B[2] < NEAR:
            whole = False
            continue
        if A[2] < NEAR or B[2] < NEAR:  # move the end behind the camera onto the near plane
            whole = False
            s = (NEAR - A[2]) / (B[2] - A[2])
            A, B = (A + s * (B - A), B) if A[2] < NEAR else (A, A + s * (B - A))
        p, q = (K @ A)[:2] / (K @ A)[2], (K @ B)[:2] / (K @ B)[2]
        seg = _clip_segment(p, q, w, h)
        if seg is None:
            whole = False
            continue
        whole = whole and np.allclose(seg[0], p) and np.allclose(seg[1], q)
        u, v = (tuple(int(c) for c in np.round(e)) for e in seg)
        cv2.line(image, u, v, colour, thickness, cv2.LINE_AA)
        drawn += 1
    return "outside" if drawn == 0 else "inside" if whole else "clipped"


def to_display(intensity: Tensor) -> np.ndarray:
    """Linear intensity :math:`(C, H, W)` (C = 1 or 3) → display RGB uint8 (99th-percentile exposure, gamma 2.2).

    Example:
        >>> to_display(torch.ones(1, 2, 2)).shape
        (2, 2, 3)
    """
    img = intensity.detach().float().cpu()
    if img.shape[0] == 1:
        img = img.expand(3, -1, -1)
    scale = torch.quantile(img.flatten(), 0.99).clamp_min(1e-8)
    img = (img / scale).clamp(0, 1) ** (1 / 2.2)
    return (img.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)


def normals_to_rgb(normals: Tensor, mask: Tensor | None = None) -> np.ndarray:
    """Unit normals :math:`(3, H, W)` → RGB ``(n + 1) / 2`` (black outside ``mask (1, H, W)``).

    Example:
        >>> normals_to_rgb(torch.tensor([0.0, 0.0, -1.0]).view(3, 1, 1))[0, 0]
        array([128, 128,   0], dtype=uint8)
    """
    rgb = ((normals.detach().float().cpu() + 1) / 2).clamp(0, 1)
    if mask is not None:
        rgb = rgb * (mask.detach().float().cpu() > 0.5)
    return (rgb.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)


def draw_box_overlay(
    image: np.ndarray, K: Tensor, extents: Tensor, R_gt: Tensor, t_gt: Tensor, R_pred: Tensor, t_pred: Tensor
) -> np.ndarray:
    """Draw the GT box (green) and the predicted box (blue) of one object on a copy of ``image``.

    Args:
        image: ``(H, W, 3)`` uint8 RGB.
        K: :math:`(3, 3)` intrinsics of ``image``.
        extents: :math:`(3,)`.
        R_gt, t_gt, R_pred, t_pred: :math:`(3, 3)`, :math:`(3,)` poses (a NaN prediction draws nothing).

    A far-off pose is drawn clipped to the image (edges behind the camera cut at :data:`NEAR`), and
    a note in the box's colour says "pred box partly outside" or "pred box outside the image".

    Returns:
        ``(H, W, 3)`` uint8 with both boxes.
    """
    out = image.copy()
    thickness = max(1, round(image.shape[0] / 160))
    Kn = K.detach().cpu().double().numpy()
    for R, t, colour, who in ((R_gt, t_gt, GT_COLOUR, "GT"), (R_pred, t_pred, PRED_COLOUR, "pred")):
        X = (box_corners(extents[None]) @ R[None].transpose(-1, -2) + t[None, None, :])[0]
        X = X.detach().cpu().double().numpy()
        if not np.isfinite(X).all():
            continue  # no pose: the title says so
        status = _draw_box(out, X, Kn, colour, thickness)
        if status != "inside":  # a far-off pose: say that its box is cut off, or not in the picture at all
            note = f"{who} box {'partly outside' if status == 'clipped' else 'outside the image'}"
            scale = max(0.3, image.shape[0] / 400)
            y = image.shape[0] - 4 - (14 * scale * (who == "GT"))
            cv2.putText(out, note, (3, int(y)), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)
    return out


#: Scalar columns of the sheet that get a colour bar: column index -> (colour map, min, max, label).
SheetColourBars = dict[int, tuple[str, float, float, str]]


def grid_figure(
    tiles: Sequence[Sequence[np.ndarray]],
    column_titles: Sequence[str] | None = None,
    tile_titles: Sequence[Sequence[str]] | None = None,
    row_labels: Sequence[str] | None = None,
    colour_bars: SheetColourBars | None = None,
) -> Any:
    """A matplotlib figure of image tiles (rows of RGB arrays), titled, with colour bars under chosen columns.

    Args:
        tiles: rows of ``(H, W, 3)`` uint8 images (rows may be shorter than the longest).
        column_titles: a title above each column of the first row.
        tile_titles: a title above each tile (one list per row).
        row_labels: a label left of each row.
        colour_bars: column index → ``(colour map name, vmin, vmax, label)``: a horizontal colour
            bar under that column saying what the colours of a scalar map mean.

    Returns:
        ``matplotlib.figure.Figure`` (the caller saves and closes it).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    rows, cols = len(tiles), max(len(r) for r in tiles)
    fig, axes = plt.subplots(
        rows, cols, figsize=(1.9 * cols, 1.9 * rows + 0.3 + (0.5 if colour_bars else 0.0)), squeeze=False
    )
    for i, row in enumerate(tiles):
        for j in range(cols):
            ax = axes[i][j]
            ax.set_xticks([])
            ax.set_yticks([])
            if j >= len(row):
                ax.axis("off")
                continue
            ax.imshow(row[j], interpolation="nearest")
            if column_titles is not None and i == 0 and j < len(column_titles):
                ax.set_title(column_titles[j], fontsize=8)
            if tile_titles is not None:
                ax.set_title(tile_titles[i][j], fontsize=7)
            if row_labels is not None and j == 0:
                ax.set_ylabel(row_labels[i], fontsize=7)
    fig.tight_layout()
    for j, (cmap, vmin, vmax, label) in (colour_bars or {}).items():
        bar = fig.colorbar(
            ScalarMappable(Normalize(vmin, vmax), cmap), ax=axes[-1][j], location="bottom", fraction=0.08, pad=0.04
        )
        bar.set_label(label, fontsize=7)
        bar.ax.tick_params(labelsize=6)
    return fig


def save_figure(fig: Any, path: str | Path, dpi: float | str = "figure") -> Path:
    """Write a matplotlib figure to ``path`` (parent folders created), close it and return the path.

    ``dpi="figure"`` keeps the figure's own resolution (matplotlib's default).
    """
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def overlay_title(name: str, image_id: int, error: float, diameter: float) -> str:
    """Title of one box overlay: the object, its image and its ADD(-S) error (mm and fraction of the diameter).

    Example:
        >>> overlay_title("cup", 12, 0.0042, 0.084)
        'cup im 12\\nADD(-S) 4.2 mm (0.05 d)'
        >>> overlay_title("cup", 12, float("nan"), 0.084)
        'cup im 12\\nno pose'
    """
    head = f"{name} im {int(image_id)}"
    if not math.isfinite(error):
        return f"{head}\nno pose"
    return f"{head}\nADD(-S) {1e3 * error:.1f} mm ({error / diameter:.2f} d)"


def save_overlays(
    path: str | Path, images: Sequence[np.ndarray], labels: Sequence[str] | None = None, cols: int = 4
) -> Path:
    """Save box overlays (from :func:`draw_box_overlay`) as one PNG grid, ``labels`` above each; returns the path."""
    labels = list(labels) if labels is not None else [""] * len(images)
    rows = [list(images[i : i + cols]) for i in range(0, len(images), cols)]
    titles = [labels[i : i + cols] for i in range(0, len(images), cols)]
    return save_figure(grid_figure(rows, tile_titles=titles), path, dpi=110)


SHEET_COLUMNS = (
    "input (S0/2)",
    "DOLP",
    "AOLP",
    "prior N_d",
    "prior N_s1",
    "pred normals",
    "GT normals",
    "pred NOCS",
    "GT NOCS",
)
#: The sheet's scalar maps and their colour maps: DOLP in [0, 1] (viridis), AOLP in [0, π) (hsv, cyclic).
SHEET_COLOUR_BARS: SheetColourBars = {1: ("viridis", 0.0, 1.0, "DOLP"), 2: ("hsv", 0.0, math.pi, "AOLP (rad)")}


def save_sheet(path: str | Path, rows: Sequence[Sequence[np.ndarray]], labels: Sequence[str] | None = None) -> Path:
    """Save the input / priors / predicted vs GT normals and NOCS sheet (columns :data:`SHEET_COLUMNS`,
    colour bars :data:`SHEET_COLOUR_BARS`)."""
    return save_figure(
        grid_figure(rows, SHEET_COLUMNS, row_labels=labels, colour_bars=SHEET_COLOUR_BARS), path, dpi=110
    )
