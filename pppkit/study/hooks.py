"""Hydra callback of ``pppkit-study``: before the sweep, compose every run and render its data; after it, aggregate."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from pppkit.config import plain
from pppkit.study.matrix import StudyRun, expand_study

__all__ = ["StudyCallback", "distinct_datasets", "selected_runs"]


def selected_runs(config: DictConfig) -> list[StudyRun]:
    """The runs this multirun launches: those of a ``run=a,b`` command-line override, else the whole matrix."""
    runs = expand_study(config.study)
    for override in OverridesParser.create().parse_overrides(list(config.hydra.overrides.task)):
        if override.get_key_element() == "run":
            wanted = (
                list(override.sweep_string_iterator())
                if override.is_sweep_override()
                else [override.get_value_element_as_str()]
            )
            known = {r.name for r in runs}
            unknown = [w for w in wanted if w not in known]
            if unknown:
                raise ValueError(
                    f"run={','.join(unknown)}: not runs of study {config.study.get('name')!r}; its runs: {', '.join(sorted(known))}"
                )
            return [r for r in runs if r.name in wanted]
    return runs


def distinct_datasets(data_cfgs: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The ``data`` configs that render differently, first of each kept, in order.

    Two runs share a rendering when their root, objects, camera and ``render`` settings agree: runs
    of one object whose data regimes differ (``render.extra_train_frames``) each need theirs.

    Example:
        >>> base = {"root": "d", "objects": ["fork"], "render": {"extra_train_frames": 0}}
        >>> more = {**base, "render": {"extra_train_frames": 4800}}
        >>> [c["render"]["extra_train_frames"] for c in distinct_datasets([base, more, dict(base)])]
        [0, 4800]
    """
    seen: set[str] = set()
    out = []
    for cfg in data_cfgs:
        cfg = plain(cfg)
        key = json.dumps({k: cfg.get(k) for k in ("root", "objects", "camera", "render")}, sort_keys=True, default=str)
        if key not in seen:
            seen.add(key)
            out.append(cfg)
    return out


class StudyCallback(Callback):
    """``on_multirun_start``: composes every launched run's train config (a typo fails now, not after
    hours of training) and renders each distinct dataset once, in this process, so that parallel
    launchers (joblib, SLURM) find it ready. ``on_multirun_end``: writes the study's outputs
    (:func:`~pppkit.study.outputs.write_study`)."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from pppkit.apps.data import ensure_dataset
        from pppkit.study.job import run_train_config

        experiment = config.hydra.runtime.choices.get("experiment")
        study_dir = Path(config.hydra.sweep.dir)
        overrides = list(config.hydra.overrides.task)
        data_cfgs = [
            run_train_config(run, config, experiment, overrides, study_dir / "runs" / run.name)[1].data
            for run in selected_runs(config)
        ]
        for data_cfg in distinct_datasets(data_cfgs):
            ensure_dataset(data_cfg)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        from pppkit.study.outputs import write_study

        write_study(
            config.hydra.sweep.dir,
            config.study,
            config.hydra.runtime.choices.get("experiment"),
            f"val/{config.pnp.primary}/add_s@0.1d",
        )
