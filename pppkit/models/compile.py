"""``torch.compile`` for training: a network and its losses compiled in place, parameter names kept.

Inductor fuses the elementwise work around the convolutions (batch norm, ReLU, the priors' math,
the losses) in forward and backward; oneDNN still runs the convolutions. Each module is compiled
with :meth:`torch.nn.Module.compile`, which keeps the module object, its parameters and its
``state_dict`` keys (no ``_orig_mod.`` prefix), so the optimizer, checkpoints and Lightning see the
same model. The first call of each input shape compiles (several graphs for PPP-Net: its input
checks split the graph; a minute or more on a 2-core CPU, less with inductor's on-disk cache
warm); later calls run the compiled code. ``benchmarks/train.py`` measures the speed-up and
reports the compile time apart.
"""

from __future__ import annotations

from typing import Any

from torch import nn

__all__ = ["compile_for_training"]


def compile_for_training(*modules: nn.Module, dynamic: bool | None = False, **options: Any) -> tuple[nn.Module, ...]:
    """Compile modules in place with ``torch.compile`` for the training step.

    Compile the network and the loss modules (each is one compiled region; autograd compiles
    the backward of each). ``dynamic=False`` (default) specialises on the batch size: the fastest
    code, and one more compilation for each other size met (the last, partial batch of an epoch),
    up to dynamo's cache limit; ``None`` lets dynamo switch to a shape-generic graph on the second
    size.

    Args:
        modules: the modules to compile (e.g. ``PPPNet``, ``PoseLoss``, ``GeometryLoss``).
        dynamic: ``torch.compile``'s ``dynamic``.
        options: further keyword arguments of ``torch.compile`` (``mode``, ``backend``, ``options``).

    Returns:
        The same modules, compiled (parameters and ``state_dict`` keys unchanged).

    Example:
        >>> net = nn.Linear(2, 2)
        >>> keys = list(net.state_dict())
        >>> (same,) = compile_for_training(net)
        >>> same is net and list(net.state_dict()) == keys
        True
    """
    if not modules:
        raise ValueError("compile_for_training needs at least one module (e.g. the network and its losses)")
    for i, module in enumerate(modules):
        if not isinstance(module, nn.Module):
            raise TypeError(f"modules[{i}] must be a torch.nn.Module, got {type(module).__name__}")
    for module in modules:
        module.compile(dynamic=dynamic, **options)
    return modules
