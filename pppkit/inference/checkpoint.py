"""Reading pppkit checkpoints without Lightning: ``torch.load(weights_only=True)`` → the trained pose model + metadata."""

from __future__ import annotations

import pickle
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from pppkit._errors import MissingFileError, UserError
from pppkit.config import instantiate_trusted
from pppkit.models import PoseModel

__all__ = ["NET_PREFIX", "CheckpointError", "load_checkpoint", "load_weights", "net_from_checkpoint"]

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
        raise MissingFileError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, KeyError, ValueError, AttributeError) as err:
        # `from None`: torch's own message advises weights_only=False, i.e. running the file's code
        raise CheckpointError(f"{path}: cannot read this checkpoint: {_unreadable_reason(err)}") from None
    if not isinstance(ckpt, Mapping) or "state_dict" not in ckpt or "model" not in ckpt.get("hyper_parameters", {}):
        raise CheckpointError(f"{path}: not a pppkit checkpoint (needs 'state_dict' and 'hyper_parameters.model')")
    return dict(ckpt)


def net_from_checkpoint(
    ckpt: Mapping[str, Any],
    trust: str | Sequence[str] | None = (),
    *,
    model: PoseModel | None = None,
    source: str = "checkpoint",
) -> PoseModel:
    """Rebuild the pose model a checkpoint stores (its composed model config) and load its weights (strict).

    The model config is instantiated with :func:`~pppkit.config.instantiate_trusted`: only
    callables under ``pppkit.`` and under the ``trust`` modules, never an arbitrary ``_target_``
    read from the file. A top-level ``encoder_weights`` (a pretrained file read at construction)
    is not read again: the trained weights come from the state dict.

    Args:
        ckpt: a dict from :func:`load_checkpoint`.
        trust: modules whose callables the model config may name besides pppkit's (a user's own
            model, e.g. ``["mypkg"]``).
        model: load the weights into this model instead of building one (needed for a
            checkpoint of a model built in Python, which stores no config).
        source: where the checkpoint came from, for the messages.

    Returns:
        The :class:`~pppkit.models.PoseModel` in eval mode.

    Raises:
        UntrustedTargetError: the config names a callable outside pppkit and ``trust``.
        CheckpointError: no model config and no ``model``, a config that builds no pose model, or
            weights that do not fit the model (one line naming the first differing keys).
    """
    cfg = ckpt["hyper_parameters"].get("model")
    if model is None:
        if cfg is None:
            raise CheckpointError(
                f"{source}: the checkpoint stores no model config (its model was built in Python): pass model="
            )
        cfg = {**cfg, "encoder_weights": None} if "encoder_weights" in cfg else cfg
        model = instantiate_trusted(cfg, trust, source=source)
        if not isinstance(model, PoseModel):
            raise CheckpointError(f"{source}: {cfg['_target_']} built a {type(model).__name__}, not a pppkit PoseModel")
    state = {k[len(NET_PREFIX) :]: v for k, v in ckpt["state_dict"].items() if k.startswith(NET_PREFIX)}
    load_weights(model, state, source)
    return model.eval()


def load_weights(model: torch.nn.Module, state: Mapping[str, torch.Tensor], source: str = "checkpoint") -> None:
    """``model.load_state_dict(state, strict=True)``, failing with one line instead of a key dump.

    Raises:
        CheckpointError: naming how many keys are missing / unexpected / of another shape, with the first of each.
    """
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [k for k in own if k in state and tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or unexpected or shapes:
        parts = [
            f"{len(keys)} {what} (first: {keys[0]})"
            for what, keys in (("missing", missing), ("unexpected", unexpected), ("of another shape", shapes))
            if keys
        ]
        raise CheckpointError(
            f"{source}: the weights do not fit {type(model).__name__}: {'; '.join(parts)} — "
            "the checkpoint was written for another model or size"
        )
    model.load_state_dict(dict(state), strict=True)
