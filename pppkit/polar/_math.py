"""Numerically safe elementwise helpers shared by the polarisation modules (private)."""

from __future__ import annotations

import torch
from torch import Tensor


def tracks_grad(*xs: Tensor) -> bool:
    """Whether autograd records an op on any of ``xs`` (grad mode on and one requires grad)."""
    return torch.is_grad_enabled() and any(x.requires_grad for x in xs)


# Without autograd the same values come from cheaper kernels: torch.where is ~20x slower than an
# arithmetic op on CPU, and only the gradients need it.


def safe_sqrt(x: Tensor) -> Tensor:
    """``sqrt(max(x, 0))`` with a zero (not infinite) gradient at ``x <= 0``; NaN propagates."""
    if not tracks_grad(x):
        return torch.sqrt(torch.clamp(x, min=0.0))  # clamp keeps NaN
    keep = ~(x <= 0)  # True for NaN, so NaN flows through the sqrt branch
    return torch.where(keep, torch.sqrt(torch.where(keep, x, 1.0)), 0.0)


def safe_div(num: Tensor, den: Tensor) -> Tensor:
    """``num / den`` where ``den != 0``, else 0, with finite gradients; NaN propagates."""
    if not tracks_grad(num, den):
        return torch.div(num, den).masked_fill_(den == 0, 0.0)
    keep = den != 0  # True for NaN
    return torch.where(keep, num / torch.where(keep, den, 1.0), 0.0)


def as_eta(eta: float | Tensor, like: Tensor, name: str = "eta") -> float | Tensor:
    """Check a refractive index and broadcast it against ``like``.

    A float stays a float. A ``(B,)`` tensor is viewed as ``(B, 1, ..., 1)`` when ``like`` is
    ``(B, ...)``; any other tensor must broadcast to ``like.shape`` without changing it.
    Every value must be > 1 (NaN is refused too).
    """
    if isinstance(eta, bool) or not isinstance(eta, (int, float, Tensor)):
        raise TypeError(f"{name} must be a float or a Tensor, got {type(eta).__name__}")
    if not isinstance(eta, Tensor):
        if not float(eta) > 1.0:
            raise ValueError(f"{name} must be > 1, got {eta}")
        return float(eta)
    if not eta.is_floating_point():
        raise TypeError(f"{name} must be a floating-point tensor, got {eta.dtype}")
    eta = eta.to(device=like.device, dtype=like.dtype)
    if eta.ndim == 1 and like.ndim > 1 and eta.shape[0] == like.shape[0]:
        eta = eta.view(-1, *([1] * (like.ndim - 1)))
    else:
        try:
            shape = torch.broadcast_shapes(eta.shape, like.shape)
        except RuntimeError:
            shape = None
        if shape != like.shape:
            raise ValueError(
                f"{name} of shape {tuple(eta.shape)} does not broadcast to {tuple(like.shape)} "
                "(give a float, a (B,) tensor or a tensor broadcastable to the input)"
            )
    # a value check reads the data: torch.export and torch.compile cannot trace it (it would split a
    # compiled graph in two); callers validate before exporting, and eager calls check
    if not torch.compiler.is_compiling() and not bool((eta > 1.0).all()):
        raise ValueError(f"{name} must be > 1 everywhere, got min {eta.min().item()}")
    return eta
