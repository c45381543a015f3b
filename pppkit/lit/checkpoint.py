"""Reading pppkit checkpoints without Lightning: ``torch.load(weights_only=True)`` → PPPNet + metadata."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from pppkit.models import PPPNet

__all__ = ["NET_PREFIX", "load_checkpoint", "net_from_checkpoint"]

#: Attribute name of the network inside :class:`~pppkit.lit.PPPLitModule` (state-dict key prefix).
NET_PREFIX = "net."


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint safely (``weights_only=True``: plain containers and tensors only).

    Args:
        path: a ``.ckpt`` written by ``pppkit-train`` (Lightning format).
        map_location: device for the tensors.

    Returns:
        The checkpoint dict (``state_dict``, ``hyper_parameters``, ``global_step``, ``optimizer_states``, ...).

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not a pppkit checkpoint (no ``state_dict`` / ``hyper_parameters.model``).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    ckpt = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(ckpt, Mapping) or "state_dict" not in ckpt or "model" not in ckpt.get("hyper_parameters", {}):
        raise ValueError(f"{path}: not a pppkit checkpoint (needs 'state_dict' and 'hyper_parameters.model')")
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
