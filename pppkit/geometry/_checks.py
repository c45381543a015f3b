"""Shape and type checks shared by the geometry and PnP modules."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor


def check_tensor(x: object, name: str) -> Tensor:
    """Raise TypeError unless ``x`` is a tensor; return it."""
    if not isinstance(x, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    return x


def check_shape(x: object, name: str, shape: Sequence[int | str | None], *, leading: bool = False) -> Tensor:
    """Check ``x`` against ``shape``: ints must match, ``None`` or a label such as ``"B"`` match anything.

    With ``leading=True`` any number of leading dims may precede ``shape``.
    """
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
