"""Studies: a declared matrix of training runs (objects × variants × seeds) through Hydra's multirun.

``pppkit-study study=core`` (``conf/study.yaml`` + ``conf/study/core.yaml``; presets tiny, core,
extended) trains every run with the same data, recipe and optimisation steps, skips finished runs
and resumes interrupted ones, and aggregates the test reports into ``study.md`` / ``study.json`` with a bar chart and the
learning curves (docs/study.md). The modules, one job each:

- :mod:`~pppkit.study.matrix` — the matrix's runs and each run's train overrides;
- :mod:`~pppkit.study.state` — finished / interrupted / new;
- :mod:`~pppkit.study.timing` — training wall time and samples/s (a Lightning callback);
- :mod:`~pppkit.study.job` — one job of the sweep;
- :mod:`~pppkit.study.aggregate` — figures per run, mean and spread over seeds;
- :mod:`~pppkit.study.tables`, :mod:`~pppkit.study.plots`, :mod:`~pppkit.study.outputs` — the files;
- :mod:`~pppkit.study.hooks` — the Hydra callback (render before, aggregate after);
- :mod:`~pppkit.study.resolvers`, :mod:`~pppkit.study.cli` — the entry point.
"""

from pppkit.study.aggregate import FIGURES, SPREAD, aggregate_runs, compare_to_reference, read_run_figures, spread
from pppkit.study.matrix import StudyRun, expand_study, merge_overrides, override_key, run_name, train_overrides
from pppkit.study.outputs import write_study
from pppkit.study.state import RUN_RECORD, RunState, last_checkpoint, read_run_record, run_state
from pppkit.study.tables import format_spread, study_markdown, write_study_files

__all__ = [
    "FIGURES",
    "RUN_RECORD",
    "RunState",
    "SPREAD",
    "StudyRun",
    "aggregate_runs",
    "compare_to_reference",
    "expand_study",
    "format_spread",
    "last_checkpoint",
    "merge_overrides",
    "override_key",
    "read_run_figures",
    "read_run_record",
    "run_name",
    "run_state",
    "spread",
    "study_markdown",
    "train_overrides",
    "write_study",
    "write_study_files",
]
