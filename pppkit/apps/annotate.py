"""Hydra entry point ``pppkit-annotate``: ground-truth maps from meshes and poses (``conf/annotate.yaml``).

Example (shell)::

    pppkit-annotate root=/data/mybop layout=bop
"""

from __future__ import annotations

import json

import hydra
from omegaconf import DictConfig, OmegaConf

from pppkit.apps.cli import CONFIG_PATH
from pppkit.apps.errors import exit_on_user_error

__all__ = ["annotate"]


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="annotate")
@exit_on_user_error(command="pppkit-annotate")
def annotate(cfg: DictConfig) -> None:
    """Run :func:`pppkit.data.annotate_dataset` with the config's keys; print its summary as one JSON line."""
    from pppkit.data import annotate_dataset

    kwargs = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)  # root=??? names the override
    kwargs.pop("hydra", None)
    print(json.dumps(annotate_dataset(kwargs.pop("root"), **kwargs)))
