"""From a ``data`` config to a rendered dataset and a :class:`~pppkit.data.PolarDataModule`."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from pppkit.config import plain

__all__ = [
    "DATAMODULE_EXCLUDE",
    "build_datamodule",
    "camera_from_config",
    "check_data_root",
    "ensure_dataset",
    "object_info",
    "run_render",
]

#: Keys of a ``data`` config that are not PolarDataModule arguments.
DATAMODULE_EXCLUDE = ("name", "render", "camera", "overwrite")


def camera_from_config(camera: Mapping[str, Any] | None) -> Any:
    """``Camera`` from a mapping of its fields, with an optional ``scale`` resampling (None = the paper's camera).

    Example:
        >>> camera_from_config({"scale": 0.5}).width
        306
    """
    from pppkit.sim import Camera

    return Camera.from_any(camera)


def ensure_dataset(data_cfg: Mapping[str, Any], *, force: bool = False, progress: bool = True) -> Path | None:
    """Render the simulated dataset of ``data_cfg`` where frames are missing (resumable, skips finished frames).

    A config without a ``render`` section (real data, or ``root: null`` for on-the-fly simulation)
    is left alone unless ``force`` (then it is an error). A dataset under ``root`` rendered with
    other settings (its ``fingerprint.json``) raises
    :class:`~pppkit.data.fingerprint.DatasetMismatchError`, unless ``data_cfg.overwrite`` is true:
    then it is deleted and rendered afresh.

    Args:
        data_cfg: a ``data`` config (``root``, ``objects``, ``render``: :func:`pppkit.data.write_dataset` kwargs).
        force: require a ``render`` section (``pppkit-render``).
        progress: tqdm bar.

    Returns:
        The dataset root, or None when nothing is rendered.
    """
    cfg = plain(data_cfg)
    render = cfg.get("render")
    if not render or cfg.get("root") is None:
        if force:
            raise ValueError(
                "data: nothing to render — the config needs `root` and a `render` section (e.g. data=simulated)"
            )
        return None
    from pppkit.data import write_dataset

    render = dict(render)
    write_dataset(
        cfg["root"],
        cfg.get("objects"),
        camera=camera_from_config(cfg.get("camera")),
        overwrite=bool(cfg.get("overwrite", False)),
        progress=progress,
        **render,
    )
    return Path(cfg["root"])


def build_datamodule(data_cfg: Mapping[str, Any], seed: int) -> Any:
    """:class:`~pppkit.data.PolarDataModule` from a ``data`` config (its ``roi`` node: the ROI geometry)."""
    from pppkit.data import PolarDataModule

    cfg = check_data_root(plain(data_cfg))
    kwargs = {k: v for k, v in cfg.items() if k not in DATAMODULE_EXCLUDE}
    camera = camera_from_config(cfg.get("camera")) if cfg.get("root") is None else None
    return PolarDataModule(**kwargs, seed=int(seed), camera=camera)


def check_data_root(cfg: Mapping[str, Any]) -> Mapping[str, Any]:
    """``cfg`` (a plain data config) when its ``root`` can be read; else a :class:`pppkit.UserError` naming the override.

    A root is required and must be a folder unless the config renders into it (``render``) or
    simulates on the fly (``root: null`` with a ``render``-less simulated config).
    """
    from pppkit._errors import UserError
    from pppkit.apps.errors import command_name

    root = cfg.get("root")
    fix = f"{command_name()} data=layout data.root=/path/to/dataset"
    if root == "???":  # plain() keeps a mandatory value unset as its marker
        raise UserError(f"data.root is required: {fix}")
    if root is not None and not cfg.get("render") and not Path(root).is_dir():
        raise UserError(
            f"data.root={root}: the folder does not exist; point data.root at a dataset in the PPP-Net "
            f"layout ({fix}), or render one with pppkit-render"
        )
    return cfg


def object_info(datamodule: Any) -> list[dict[str, Any]]:
    """Per-object facts the Predictor needs (obj_id, name, eta, extents, diameter, symmetric), as plain types.

    Uses ``datamodule.object_info()`` when it exists, else the ``metas`` of its datasets
    (:class:`~pppkit.data.ObjectMeta`).
    """
    if callable(getattr(datamodule, "object_info", None)):
        return plain(datamodule.object_info())
    datamodule.setup("fit")
    metas: dict[int, Any] = {}
    for ds in getattr(datamodule, "datasets", {}).values():
        metas.update(getattr(ds, "metas", {}))
    return [m.summary() for m in sorted(metas.values(), key=lambda m: m.obj_id)]


def run_render(cfg: DictConfig) -> Path:
    """Render (or complete, it is resumable) the simulated dataset described by ``cfg.data``."""
    root = ensure_dataset(cfg.data, force=True)
    print(json.dumps({"dataset": str(root)}))
    return root
