"""Reading pppkit checkpoints without Lightning: ``torch.load(weights_only=True)`` → PPPNet + metadata."""

from __future__ import annotations

import pickle
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from pppkit._errors import UserError
from pppkit.models import PPPNet

__all__ = ["NET_PREFIX", "CheckpointError", "load_checkpoint", "net_from_checkpoint"]

#: Attribute name of the network inside :class:`~pppkit.training.PPPLitModule` (state-dict key prefix).
NET_PREFIX = "net."


class CheckpointError(UserError):
    """A file that cannot be read as a pppkit checkpoint (corrupt, truncated, unsafe or of another program)."""


def _unreadable_reason(err: Exception) -> str:
    """Why ``torch.load(weights_only=True)`` failed, in words that do not advise unsafe loading."""
    unsafe = re.search(r"Unsupported global: GLOBAL (\S+)", str(err))
    if unsafe:
        return (
            f"it holds Python objects ({unsafe.group(1)}) besides plain containers, numbers, strings and "
            "tensors, so it was not written by pppkit-train; pppkit reads checkpoints only safely "
            "(weights_only=True) and never runs code from one"
        )
    return f"the file is corrupt, truncated or not a torch checkpoint ({type(err).__name__})"


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint safely (``weights_only=True``: plain containers and tensors only).

    Args:
        path: a ``.ckpt`` written by ``pppkit-train`` (Lightning format).
        map_location: device for the tensors.

    Returns:
        The checkpoint dict (``state_dict``, ``hyper_parameters``, ``global_step``, ``optimizer_states``, ...).

    Raises:
        FileNotFoundError: no file at ``path``.
        CheckpointError: the file cannot be read safely (corrupt, truncated, holds arbitrary Python
            objects) or is not a pppkit checkpoint (no ``state_dict`` / ``hyper_parameters.model``);
            the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, KeyError, ValueError, AttributeError) as err:
        # `from None`: torch's own message advises weights_only=False, i.e. running the file's code
        raise CheckpointError(f"{path}: cannot read this checkpoint: {_unreadable_reason(err)}") from None
    if not isinstance(ckpt, Mapping) or "state_dict" not in ckpt or "model" not in ckpt.get("hyper_parameters", {}):
        raise CheckpointError(f"{path}: not a pppkit checkpoint (needs 'state_dict' and 'hyper_parameters.model')")
    return dict(ckpt)


def net_from_checkpoint(ckpt: Mapping[str, Any]) -> PPPNet:
    """Build the PPP-Net described by a checkpoint's hyperparameters and load its weights (strict).

    Args:
        ckpt: a dict from :func:`load_checkpoint`.

    Returns:
        :class:`~pppkit.models.PPPNet` in eval mode.
    """
    # the trained weights come from the state dict: the pretrained file (maybe absent here) is not read again
    net = PPPNet(**{**ckpt["hyper_parameters"]["model"], "encoder_weights": None})
    state = {k[len(NET_PREFIX) :]: v for k, v in ckpt["state_dict"].items() if k.startswith(NET_PREFIX)}
    net.load_state_dict(state, strict=True)
    return net.eval()
