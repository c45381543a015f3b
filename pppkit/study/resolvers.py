"""OmegaConf resolvers of ``conf/study.yaml``: the sweep over the matrix's runs and the Hydra mode."""

from __future__ import annotations

from typing import Any

from omegaconf import OmegaConf

from pppkit.study.matrix import expand_study

__all__ = ["register_resolvers", "study_mode", "study_runs"]


def study_runs(study: Any) -> str:
    """Hydra's sweep string over every run of a study: ``cup-rgb-s0,cup-rgb-s1,...``.

    Example:
        >>> study_runs({"objects": ["cup"], "variants": {"rgb": [], "full": []}, "seeds": [0]})
        'cup-rgb-s0,cup-full-s0'
    """
    return ",".join(r.name for r in expand_study(study))


def study_mode(aggregate_only: Any) -> str:
    """``RUN`` (one job that only aggregates) when ``aggregate_only`` is true, else ``MULTIRUN`` (the sweep).

    Example:
        >>> study_mode(True), study_mode(False)
        ('RUN', 'MULTIRUN')
    """
    if not isinstance(aggregate_only, bool):
        raise ValueError(f"aggregate_only must be true or false, got {aggregate_only!r}")
    return "RUN" if aggregate_only else "MULTIRUN"


def register_resolvers() -> None:
    """Register ``pppkit.study_runs`` and ``pppkit.study_mode`` (once per process)."""
    for name, fn in (("pppkit.study_runs", study_runs), ("pppkit.study_mode", study_mode)):
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, fn)
