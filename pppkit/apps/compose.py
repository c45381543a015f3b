"""Hydra composition outside ``hydra.main``: a config of ``pppkit/conf``, or a model built from ``conf/model``.

The yaml files are the one description of PPP-Net and its ablations; Python code that wants one
of them (a notebook, a benchmark, a test) composes it here instead of repeating it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from omegaconf import DictConfig, OmegaConf

from pppkit.config import instantiate_trusted, plain

__all__ = ["compose", "compose_model", "model_config"]


def compose(config: str = "train", overrides: Sequence[str] = ()) -> DictConfig:
    """Compose ``pppkit/conf/<config>.yaml`` with command-line style overrides (what ``hydra.main`` builds).

    Example:
        >>> compose("train", ["model=rgb", "model/size=tiny"]).model.branches.rgb.fusion._target_
        'pppkit.models.MeanImage'
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    with initialize_config_module("pppkit.conf", version_base="1.3"):
        return hydra_compose(config, overrides=list(overrides))


def model_config(model: str = "pppnet", overrides: Sequence[str] = ()) -> dict[str, Any]:
    """The composed ``model`` node of ``conf/model/<model>.yaml`` as plain data (interpolations resolved).

    Args:
        model: a ``conf/model`` entry: ``pppnet``, ``rgb``, ``polar_rgb``, ``polar_rgb_normals``, ``concat``.
        overrides: train-config overrides, e.g. ``["model/size=tiny", "model.pnp_grad=0.5"]``.

    Example:
        >>> cfg = model_config("rgb", ["model/size=tiny"])
        >>> cfg["_target_"], cfg["in_size"], cfg["branches"]["polar"]
        ('pppkit.models.PPPNet', 64, None)
    """
    cfg = compose("train", [f"model={model}", *overrides])
    return plain(OmegaConf.to_container(cfg.model, resolve=True))


def compose_model(model: str = "pppnet", overrides: Sequence[str] = (), trust: Sequence[str] = ()) -> Any:
    """Build a model from ``conf/model/<model>.yaml`` with overrides (:func:`model_config`, then instantiation).

    Example:
        >>> net = compose_model("polar_rgb", ["model/size=tiny"])
        >>> type(net).__name__, net.predicts_normals, sorted(net.encoders)
        ('PPPNet', False, ['polar'])
    """
    return instantiate_trusted(model_config(model, overrides), trust, source=f"conf/model/{model}.yaml")
