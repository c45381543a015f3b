"""Symmetry transformations of BOP ``models_info.json`` entries (discretised like the BOP toolkit)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from kornia.geometry.conversions import axis_angle_to_rotation_matrix
from torch import Tensor

from pppkit._units import BOP_UNITS, metres_per_unit

__all__ = ["pad_symmetries", "symmetry_transforms"]


def _as_array(value: Any, shape: tuple[int, ...], name: str) -> Tensor:
    try:
        out = torch.as_tensor(value, dtype=torch.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: expected numbers of shape {shape}, got {value!r}") from err
    if out.numel() != math.prod(shape):
        raise ValueError(f"{name}: expected {math.prod(shape)} numbers (shape {shape}), got shape {tuple(out.shape)}")
    return out.reshape(shape)


def symmetry_transforms(
    info: Mapping[str, Any],
    max_step: float = 0.01,
    *,
    unit: str | None = None,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> tuple[Tensor, Tensor]:
    """Return the set of symmetry transformations of an object, identity included.

    Follows the BOP toolkit (``misc.get_symmetry_transformations``): every continuous symmetry
    (``axis``, ``offset``) is discretised into ``n = ceil(pi / max_step)`` rotations by
    ``i * 2 pi / n``, ``i = 0 .. n - 1`` (0.01 gives 315, identity included), with
    ``t = offset - R offset``; the result combines every discrete symmetry ``(R_d, t_d)``
    (identity first, then ``symmetries_discrete`` in file order) with every continuous one as
    ``(R_c R_d, R_c t_d + t_c)`` (discrete outer, continuous inner). Without continuous
    symmetries it is the discrete set alone. A symmetry maps model points ``x -> R x + t``.

    Args:
        info: one ``models_info.json`` entry with optional ``symmetries_discrete`` (flattened
            row-major 4x4 matrices) and ``symmetries_continuous`` (dicts with ``axis`` and
            ``offset``).
        max_step: BOP's ``max_sym_disc_step`` (> 0).
        unit: length unit of the entry's translations, ``"mm"`` (BOP files) or ``"m"``;
            ``None`` reads ``info["unit"]`` (set to ``"m"`` by :func:`pppkit.io.load_models_info`)
            and falls back to ``"mm"``.
        dtype: output dtype (computed in float64).
        device: output device.

    Returns:
        ``(R (M, 3, 3), t (M, 3))`` with ``t`` in metres, ``M = (1 + D) * max(1, C * n)`` for
        ``D`` discrete and ``C`` continuous symmetries.

    Example:
        >>> R, t = symmetry_transforms({"symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]})
        >>> R.shape, t.shape
        (torch.Size([315, 3, 3]), torch.Size([315, 3]))
        >>> bool(torch.allclose(R[0], torch.eye(3)))
        True
    """
    if not max_step > 0:
        raise ValueError(f"max_step must be > 0, got {max_step}")
    unit = unit if unit is not None else str(info.get("unit", "mm"))
    scale = metres_per_unit(unit, allowed=BOP_UNITS)

    rot_d = [torch.eye(3, dtype=torch.float64)]
    trans_d = [torch.zeros(3, dtype=torch.float64)]
    for i, sym in enumerate(info.get("symmetries_discrete") or []):
        mat = _as_array(sym, (4, 4), f"symmetries_discrete[{i}]")
        rot_d.append(mat[:3, :3])
        trans_d.append(mat[:3, 3] * scale)
    R_d, t_d = torch.stack(rot_d), torch.stack(trans_d)

    steps = math.ceil(math.pi / max_step)
    angles = torch.arange(steps, dtype=torch.float64) * (2.0 * math.pi / steps)
    rot_c, trans_c = [], []
    for i, sym in enumerate(info.get("symmetries_continuous") or []):
        if not isinstance(sym, Mapping) or "axis" not in sym or "offset" not in sym:
            raise ValueError(f"symmetries_continuous[{i}]: expected a dict with 'axis' and 'offset', got {sym!r}")
        axis = _as_array(sym["axis"], (3,), f"symmetries_continuous[{i}].axis")
        norm = torch.linalg.vector_norm(axis)
        if norm == 0:
            raise ValueError(f"symmetries_continuous[{i}].axis is the zero vector")
        offset = _as_array(sym["offset"], (3,), f"symmetries_continuous[{i}].offset") * scale
        R = axis_angle_to_rotation_matrix(angles[:, None] * (axis / norm))
        rot_c.append(R)
        trans_c.append(offset - R @ offset)
    if rot_c:
        R_c, t_c = torch.cat(rot_c), torch.cat(trans_c)
        R = (R_c[None] @ R_d[:, None]).reshape(-1, 3, 3)
        t = ((R_c[None] @ t_d[:, None, :, None])[..., 0] + t_c[None]).reshape(-1, 3)
    else:
        R, t = R_d, t_d
    return R.to(dtype=dtype, device=device), t.to(dtype=dtype, device=device)


def pad_symmetries(transforms: Sequence[tuple[Tensor, Tensor]], num: int | None = None) -> tuple[Tensor, Tensor]:
    """Stack per-object symmetry sets into a batch, padding each with the identity.

    The identity is a member of every set, so padding with it changes neither minima over the set
    (losses, ADD-S-like metrics) nor which element is best.

    Args:
        transforms: ``B`` pairs ``(R (M_b, 3, 3), t (M_b, 3))``, e.g. from :func:`symmetry_transforms`.
        num: padded size ``M`` (``>= max M_b``); ``None`` uses ``max M_b``.

    Returns:
        ``(R (B, M, 3, 3), t (B, M, 3))`` on the device and dtype of the first pair.

    Example:
        >>> a = symmetry_transforms({})
        >>> b = symmetry_transforms({"symmetries_discrete": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]})
        >>> R, t = pad_symmetries([a, b])
        >>> R.shape, t.shape
        (torch.Size([2, 2, 3, 3]), torch.Size([2, 2, 3]))
        >>> bool(torch.equal(R[0, 1], torch.eye(3)))
        True
    """
    if len(transforms) == 0:
        raise ValueError("transforms: expected at least one (R, t) pair, got an empty sequence")
    for i, (R, t) in enumerate(transforms):
        if R.ndim != 3 or R.shape[1:] != (3, 3) or t.shape != (R.shape[0], 3):
            raise ValueError(
                f"transforms[{i}]: expected R (M, 3, 3) and t (M, 3), got {tuple(R.shape)} and {tuple(t.shape)}"
            )
    size = max(R.shape[0] for R, _ in transforms)
    if num is None:
        num = size
    elif num < size:
        raise ValueError(f"num={num} is smaller than the largest symmetry set ({size})")
    ref = transforms[0][0]
    eye = torch.eye(3, dtype=ref.dtype, device=ref.device)
    Rs, ts = [], []
    for R, t in transforms:
        pad = num - R.shape[0]
        R = R.to(ref)
        t = t.to(ref)
        Rs.append(torch.cat([R, eye.expand(pad, 3, 3)]))
        ts.append(torch.cat([t, t.new_zeros(pad, 3)]))
    return torch.stack(Rs), torch.stack(ts)
