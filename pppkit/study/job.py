"""One job of a study's multirun: skip a finished run, resume an interrupted one, else train it (= ``pppkit-train``)."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from pppkit.study.matrix import StudyRun, expand_study, override_key, train_overrides
from pppkit.study.state import RUN_RECORD, RunState, last_checkpoint, read_run_record, run_state
from pppkit.study.timing import TrainTimer, timing_summary

__all__ = [
    "STUDY_KEYS",
    "check_launchable",
    "command_line_train_overrides",
    "find_run",
    "run_study_job",
    "run_train_config",
]

#: Keys of the study config that are not train-config keys (left out of each run's train overrides).
STUDY_KEYS = ("study", "run", "aggregate_only", "experiment")


def command_line_train_overrides(task_overrides: Sequence[str]) -> list[str]:
    """The train-config overrides among a study job's Hydra task overrides (study keys dropped).

    Example:
        >>> command_line_train_overrides(["study=core", "study.seeds=[0]", "run=cup-rgb-s0", "trainer=ddp", "experiment=paper"])
        ['trainer=ddp']
    """
    return [o for o in task_overrides if override_key(o).split(".", 1)[0].split("/", 1)[0] not in STUDY_KEYS]


def find_run(study: Mapping[str, Any], name: str | None) -> StudyRun:
    """The run of the study's matrix called ``name``.

    Raises:
        ValueError: no run of that name (the message lists the study's runs).
    """
    runs = {r.name: r for r in expand_study(study)}
    if name not in runs:
        raise ValueError(f"run={name!r} is not a run of study {study.get('name')!r}; its runs: {', '.join(runs)}")
    return runs[name]


def check_launchable(trainer: Mapping[str, Any], environ: Mapping[str, str]) -> None:
    """Refuse a DDP strategy that would make Lightning re-launch the script (it would re-run the whole study).

    Lightning's ``strategy=ddp`` starts its other processes by running the command line again,
    unless a cluster already started one process per device (SLURM, e.g. the submitit launcher
    with ``tasks_per_node`` = devices; torchrun). Inside a study use ``ddp_spawn`` on one machine.

    Raises:
        ValueError: ``strategy`` is ``ddp`` on more than one device outside SLURM or torchrun.
    """
    strategy = str(trainer.get("strategy", "auto"))
    devices = trainer.get("devices", 1)
    several = devices not in (1, "1", [0]) or int(trainer.get("num_nodes", 1)) > 1
    external = "SLURM_NTASKS" in environ or "LOCAL_RANK" in environ or "TORCHELASTIC_RUN_ID" in environ
    if (
        strategy.startswith("ddp")
        and not strategy.startswith(("ddp_spawn", "ddp_fork", "ddp_notebook"))
        and several
        and not external
    ):
        raise ValueError(
            f"trainer.strategy={strategy} with devices={devices}: Lightning would re-run the pppkit-study command in each "
            "new process. In a study use trainer.strategy=ddp_spawn on one machine, or run under SLURM "
            "(hydra/launcher=submitit_slurm with hydra.launcher.tasks_per_node equal to the devices)."
        )


def run_train_config(
    run: StudyRun, cfg: DictConfig, experiment: str | None, task_overrides: Sequence[str], run_dir: Path
) -> tuple[list[str], DictConfig]:
    """The run's train overrides (with ``resume=`` for an interrupted run) and the train config they compose."""
    from hydra import compose

    overrides = train_overrides(run, cfg.study, experiment, command_line_train_overrides(task_overrides))
    if run_state(run_dir) is RunState.INTERRUPTED:
        overrides.append(f"resume={last_checkpoint(run_dir)}")
    return overrides, compose("train", overrides)


def run_study_job(cfg: DictConfig) -> float | None:
    """Run the study job of ``cfg.run`` in Hydra's job output folder; returns its test score (for sweepers).

    A finished run (``run.json``) is skipped; an interrupted one (``checkpoints/last.ckpt``, no
    ``run.json``) resumes exactly from its last checkpoint; a new one trains. Training is
    :func:`pppkit.apps.train.run_train` on the composed train config, the test split evaluated once
    on the validation-chosen checkpoint; ``timing.json`` gets the training time and
    ``run.json`` (written last) the run's facts.
    """
    from hydra.core.hydra_config import HydraConfig
    from lightning.pytorch.utilities.rank_zero import rank_zero_only

    from pppkit.apps.summary import route_lightning_logs_to_root, train_summary
    from pppkit.apps.train import run_train

    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    run = find_run(cfg.study, cfg.run)
    record = read_run_record(run_dir)
    if record is not None:
        print(f"pppkit-study: {run.name} finished before ({run_dir / RUN_RECORD}): skipped", flush=True)
        return record.get("score")
    experiment = hydra_cfg.runtime.choices.get("experiment")
    resumed = run_state(run_dir) is RunState.INTERRUPTED
    overrides, train_cfg = run_train_config(run, cfg, experiment, list(hydra_cfg.overrides.task), run_dir)
    check_launchable(train_cfg.trainer, os.environ)
    print(
        f"pppkit-study: {run.name} {'resumes from its last checkpoint' if resumed else 'starts'}: pppkit-train {' '.join(overrides)}",
        flush=True,
    )
    route_lightning_logs_to_root()
    t0 = time.perf_counter()
    outcome = run_train(train_cfg, run_dir, callbacks=[TrainTimer(run_dir / "timing.json")])
    if rank_zero_only.rank != 0:
        return None
    print(train_summary(outcome), flush=True)
    if outcome.eval is None:
        raise RuntimeError(
            f"{run.name}: training evaluated nothing on the test split (eval_after_fit=false or no checkpoint)"
        )
    segments = (
        json.loads((run_dir / "timing.json").read_text(encoding="utf-8")) if (run_dir / "timing.json").is_file() else []
    )
    record = {
        "name": run.name,
        "object": run.object,
        "variant": run.variant,
        "seed": run.seed,
        "experiment": experiment,
        "launcher": hydra_cfg.runtime.choices.get("hydra/launcher"),
        "train_overrides": [o for o in overrides if not o.startswith("resume=")],
        # the step training ended at, as the training process saw it (under ddp_spawn this process did not train)
        "global_step": int(segments[-1]["end_step"]) if segments else outcome.global_step,
        "batch_size": int(train_cfg.data.batch_size),
        "timing": timing_summary(segments),
        "job_s_last_segment": time.perf_counter() - t0,
        "resumed": resumed,
        "checkpoint": outcome.eval.report["info"].get("checkpoint"),
        "checkpoint_selected_by": outcome.eval.report["info"].get("checkpoint_selected_by"),
        "report": "eval/report.json",
        "score": outcome.eval.score,
    }
    (run_dir / RUN_RECORD).write_text(json.dumps(record, indent=2), encoding="utf-8")
    return outcome.eval.score
