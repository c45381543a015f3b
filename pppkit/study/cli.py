"""``pppkit-study``: a declared matrix of training runs through Hydra's multirun, then its aggregate.

Examples (shell)::

    pppkit-study study=core                                  # CPU, sequential (Hydra's basic launcher)
    pppkit-study study=core experiment=paper trainer=gpu     # the paper-size study on a GPU
    pppkit-study study=core hydra/launcher=joblib hydra.launcher.n_jobs=2
    pppkit-study study=core aggregate_only=true              # rebuild study.md from the finished runs
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from pppkit._errors import UserError
from pppkit.apps.cli import CONFIG_PATH
from pppkit.apps.errors import exit_on_user_error
from pppkit.apps.verbosity import quiet_unless_verbose
from pppkit.study.resolvers import register_resolvers

__all__ = ["main"]

register_resolvers()  # before hydra.main composes (also in joblib / submitit workers, which import this module)


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="study")
@exit_on_user_error(command="pppkit-study")
@quiet_unless_verbose
def main(cfg: DictConfig) -> float | None:
    """One job of the study's sweep (``run=<name>``), or with ``aggregate_only=true`` the aggregate alone."""
    if cfg.run is not None:
        from pppkit.study.job import run_study_job

        return run_study_job(cfg)
    if not cfg.aggregate_only:
        raise UserError(
            "pppkit-study runs its matrix as a Hydra multirun (hydra.mode=MULTIRUN); aggregate_only=true aggregates alone"
        )
    from pppkit.study.outputs import write_study

    hydra_cfg = HydraConfig.get()
    write_study(
        Path(hydra_cfg.sweep.dir),
        cfg.study,
        hydra_cfg.runtime.choices.get("experiment"),
        f"val/{cfg.pnp.primary}/add_s@0.1d",
    )
    return None
