"""Shape and type checks of the whole package: errors name the argument and what was seen.

One argument order everywhere: ``check_shape(x, name, shape)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor


def check_tensor(x: object, name: str) -> Tensor:
    """Raise TypeError unless ``x`` is a tensor; return it."""
    if not isinstance(x, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    return x


def check_shape(
    x: object, name: str, shape: Sequence[int | str | None], *, leading: bool = False, optional: bool = False
) -> Tensor:
    """Check ``x`` against ``shape``: ints must match, ``None`` or a label such as ``"B"`` match anything.

    With ``leading=True`` any number of leading dims may precede ``shape``; with ``optional=True``
    ``x`` may be ``None`` (returned as is).

    Example:
        >>> check_shape(torch.zeros(2, 3), "t", ("B", 3)).shape
        torch.Size([2, 3])
        >>> check_shape(torch.zeros(2, 4), "t", ("B", 3))
        Traceback (most recent call last):
        ...
        ValueError: t must have shape (B, 3), got (2, 4)
    """
    if optional and x is None:
        return x  # type: ignore[return-value]
    x = check_tensor(x, name)
    want = tuple(shape)
    got = tuple(x.shape)
    if leading:
        ok = len(got) >= len(want) and all(
            w is None or isinstance(w, str) or g == w for g, w in zip(got[len(got) - len(want) :], want)
        )
    else:
        ok = len(got) == len(want) and all(w is None or isinstance(w, str) or g == w for g, w in zip(got, want))
    if not ok:
        spec = ", ".join("*" if w is None else str(w) for w in want)
        prefix = "*, " if leading else ""
        raise ValueError(f"{name} must have shape ({prefix}{spec}), got {got}")
    return x


def check_batch(name_to_tensor: dict[str, Tensor]) -> int:
    """Check that all tensors share the first dimension; return it."""
    sizes = [t.shape[0] for t in name_to_tensor.values()]
    # compared, not converted with int(): a traced (symbolic) batch size stays symbolic
    if any(size != sizes[0] for size in sizes[1:]):
        raise ValueError(f"batch sizes differ: { {name: int(t.shape[0]) for name, t in name_to_tensor.items()} }")
    return sizes[0]


def check_positive_int(value: object, name: str) -> int:
    """Raise unless ``value`` is a positive int."""
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return value


def check_floating(x: Tensor, name: str) -> Tensor:
    """Raise TypeError unless ``x`` has a floating dtype."""
    if not torch.is_floating_point(x):
        raise TypeError(f"{name} must be a floating-point tensor, got {x.dtype}")
    return x


def check_pose_pair(R_pred: Tensor, t_pred: Tensor, R_gt: Tensor, t_gt: Tensor, points: Tensor | None = None) -> int:
    """Check ``(B, 3, 3)`` rotations, ``(B, 3)`` translations and ``(B, P, 3)`` points; return ``B``."""
    check_shape(R_pred, "R_pred", (None, 3, 3))
    B = R_pred.shape[0]
    check_shape(t_pred, "t_pred", (B, 3))
    check_shape(R_gt, "R_gt", (B, 3, 3))
    check_shape(t_gt, "t_gt", (B, 3))
    check_shape(points, "points", (B, None, 3), optional=True)
    return B
