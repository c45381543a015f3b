"""A study's matrix: objects × variants × seeds expanded into named runs, and each run's train overrides."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["StudyRun", "expand_study", "merge_overrides", "override_key", "run_name", "train_overrides"]

_NAME = re.compile(r"^[A-Za-z0-9_.]+$")  # no '-' (the run-name separator) and no ',' (Hydra's sweep separator)


@dataclass(frozen=True)
class StudyRun:
    """One training run of a study.

    Attributes:
        object: zoo name of the object trained and tested on.
        variant: the variant's name in the study.
        seed: the training seed (initialisation, batch order, augmentation; the data is the same for every seed).
        overrides: the variant's Hydra overrides of the train config.
    """

    object: str
    variant: str
    seed: int
    overrides: tuple[str, ...]

    @property
    def name(self) -> str:
        """The run's name, also its folder under ``runs/`` (:func:`run_name`)."""
        return run_name(self.object, self.variant, self.seed)


def run_name(obj: str, variant: str, seed: int) -> str:
    """Folder name of a run: ``<object>-<variant>-s<seed>``.

    Example:
        >>> run_name("fork", "polar_rgb", 1)
        'fork-polar_rgb-s1'
    """
    return f"{obj}-{variant}-s{int(seed)}"


def _names(value: Any, what: str) -> list[str]:
    if isinstance(value, str) or not isinstance(value, Sequence) or not value:
        raise ValueError(f"study.{what} must be a non-empty list, got {value!r}")
    names = [str(v) for v in value]
    bad = [n for n in names if not _NAME.match(n)]
    if bad:
        raise ValueError(f"study.{what}: names may hold letters, digits, '_' and '.' only, got {bad}")
    if len(set(names)) != len(names):
        raise ValueError(f"study.{what} lists a name twice: {names}")
    return names


def expand_study(study: Mapping[str, Any]) -> list[StudyRun]:
    """Every run of a study config (``conf/study/*.yaml``), object-major, then variant, then seed.

    Args:
        study: mapping with ``objects`` (zoo names), ``variants`` (name -> list of Hydra overrides;
            an empty list is the train config as composed) and ``seeds`` (integers).

    Raises:
        ValueError: an empty or malformed ``objects``, ``variants`` or ``seeds``, or a name that
            cannot be part of a run's folder name.

    Example:
        >>> runs = expand_study({"objects": ["cup"], "variants": {"rgb": ["model=rgb"], "full": []}, "seeds": [0, 1]})
        >>> [r.name for r in runs]
        ['cup-rgb-s0', 'cup-rgb-s1', 'cup-full-s0', 'cup-full-s1']
        >>> runs[0].overrides
        ('model=rgb',)
    """
    objects = _names(study.get("objects"), "objects")
    variants = study.get("variants")
    if not isinstance(variants, Mapping) or not variants:
        raise ValueError(f"study.variants must map variant names to lists of overrides, got {variants!r}")
    names = _names(list(variants), "variants")
    seeds_cfg = study.get("seeds")
    if isinstance(seeds_cfg, (str, int)) or not isinstance(seeds_cfg, Sequence) or not seeds_cfg:
        raise ValueError(f"study.seeds must be a non-empty list of integers, got {seeds_cfg!r}")
    seeds = [int(s) for s in seeds_cfg]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"study.seeds lists a seed twice: {seeds}")
    runs = []
    for obj in objects:
        for name in names:
            extra = variants[name] or []
            if isinstance(extra, str) or not isinstance(extra, Sequence):
                raise ValueError(f"study.variants.{name} must be a list of overrides, got {extra!r}")
            for seed in seeds:
                runs.append(StudyRun(obj, name, seed, tuple(str(o) for o in extra)))
    return runs


def override_key(override: str) -> str:
    """The key (or config group) a Hydra override sets: ``+data.x=1`` -> ``data.x``, ``model/size=tiny`` -> ``model/size``.

    Example:
        >>> override_key("+data.etas={cup:1.5}"), override_key("~logger"), override_key("model@m=rgb")
        ('data.etas', 'logger', 'model@m')
    """
    text = override.strip()
    if "=" not in text and not text.startswith("~"):
        raise ValueError(f"not a Hydra override (key=value): {override!r}")
    return text.lstrip("+~").split("=", 1)[0]


def merge_overrides(*lists: Sequence[str]) -> list[str]:
    """Concatenate override lists; an override replaces an earlier one of the same key (it keeps the later's place).

    Example:
        >>> merge_overrides(["model/size=small", "trainer.max_steps=1500"], ["trainer.max_steps=3"])
        ['model/size=small', 'trainer.max_steps=3']
    """
    merged: dict[str, str] = {}
    for overrides in lists:
        for o in overrides:
            key = override_key(o)
            merged.pop(key, None)
            merged[key] = str(o)
    return list(merged.values())


def train_overrides(
    run: StudyRun, study: Mapping[str, Any], experiment: str | None, command_line: Sequence[str] = ()
) -> list[str]:
    """The ``pppkit-train`` overrides of one run: what ``pppkit-train <these>`` composes is what the run trains.

    In order (a later override of the same key replaces an earlier one): ``experiment=<experiment>``,
    the study's recipe for that experiment (``study.recipes.<experiment>``: size, steps, data),
    ``study.overrides``, the command line's train overrides, then the run's own: its variant,
    ``data.objects=[<object>]`` and ``seed=<seed>``.

    Args:
        run: the run.
        study: the study config.
        experiment: the experiment the study was started with (``experiment=demo`` by default).
        command_line: overrides of the train config given to ``pppkit-study`` (study keys removed).

    Raises:
        ValueError: the study has no recipe for ``experiment``, or the command line sets a key
            that the study sets per run (the object, the seed or a variant's key).

    Example:
        >>> study = {"recipes": {"demo": ["trainer.max_steps=1500"]}, "overrides": []}
        >>> train_overrides(StudyRun("cup", "rgb", 1, ("model=rgb",)), study, "demo", ["trainer.max_steps=3"])
        ['experiment=demo', 'trainer.max_steps=3', 'model=rgb', 'data.objects=[cup]', 'seed=1']
    """
    recipes = study.get("recipes") or {}
    if experiment not in recipes:
        raise ValueError(
            f"the study has no recipe for experiment={experiment}: add study.recipes.{experiment} "
            f"(a list of overrides; it has {sorted(recipes)})"
        )
    own = [*run.overrides, f"data.objects=[{run.object}]", f"seed={run.seed}"]
    clash = sorted({override_key(o) for o in command_line} & {override_key(o) for o in own})
    if clash:
        raise ValueError(
            f"the command line sets {clash}, which the study sets per run ({run.name}: {own}); "
            "change the study's objects, seeds or variants instead"
        )
    return merge_overrides(
        [f"experiment={experiment}"], recipes[experiment] or [], study.get("overrides") or [], command_line, own
    )
