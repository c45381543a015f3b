"""Quiet tools: third-party INFO logging off unless ``verbose=true``.

Hydra's job logging prints every INFO record on the console; the ONNX exporter's libraries log
hundreds of them per export (``onnx_ir`` initializer de-duplication, ``onnxscript`` rewrites) and
Lightning prints its accelerator lines ("GPU available: ..."). :func:`set_verbosity` raises those
loggers to WARNING (their warnings and errors still print) and drops two known deprecation
warnings raised inside Lightning and torch; ``verbose=true`` on any CLI keeps everything.
pppkit's own progress bars, warnings and results are never touched.
"""

from __future__ import annotations

import functools
import logging
import warnings
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

__all__ = ["QUIET_LOGGERS", "quiet_unless_verbose", "set_verbosity"]

F = TypeVar("F", bound=Callable[..., Any])

#: Loggers whose INFO records are noise to a user: at WARNING unless verbose.
QUIET_LOGGERS = (
    "onnx_ir",
    "onnxscript",
    "lightning.pytorch.utilities.rank_zero",
    "lightning.fabric.utilities.rank_zero",
    "torch.onnx._internal.exporter._registration",  # "torchvision is not installed. Skipping torchvision::nms"
)
#: Warnings raised inside third-party code about its own internals (nothing a user can act on).
QUIET_WARNINGS = (r"`isinstance\(treespec, LeafSpec\)` is deprecated",)


def set_verbosity(verbose: bool) -> None:
    """Third-party INFO logging on (``verbose``) or off (WARNING and above only)."""
    for name in QUIET_LOGGERS:
        level = logging.NOTSET if verbose else logging.WARNING
        if name.startswith("torch.onnx"):
            level = logging.NOTSET if verbose else logging.ERROR
        logging.getLogger(name).setLevel(level)
    if not verbose:
        for message in QUIET_WARNINGS:
            warnings.filterwarnings("ignore", message=message)


def quiet_unless_verbose(main: F) -> F:
    """Wrap a CLI task function: :func:`set_verbosity` from its config's ``verbose`` key (default false)."""

    @functools.wraps(main)
    def wrapper(cfg: Mapping[str, Any], *args: Any, **kwargs: Any) -> Any:
        set_verbosity(bool(cfg.get("verbose", False)))
        return main(cfg, *args, **kwargs)

    return wrapper  # type: ignore[return-value]
