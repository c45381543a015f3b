"""pppkit.reporting: test-set evaluation of any pose model and what it writes.

- :func:`evaluate` / :func:`evaluate_net` — both solvers side by side on a test split, per-stage
  timing, BOP results CSVs, overlays and the input/priors/normals/NOCS sheet;
- :func:`write_report` — ``report.md`` / ``report.json`` from the evaluator's JSON;
- :func:`plot_learning_curve` — the training loss and the validation figure from ``metrics.csv``;
- provenance: what an evaluation evaluates (dataset, objects, fingerprint) and what a model was trained on.
"""

from pppkit.reporting.curves import plot_learning_curve, read_metric_series
from pppkit.reporting.evaluation import EvalOutcome, evaluate, evaluate_net, move_batch
from pppkit.reporting.provenance import (
    check_known_objects,
    data_record,
    dataset_fingerprint,
    describe_evaluation,
    describe_line,
    with_absolute_root,
)
from pppkit.reporting.report import METHOD_TITLES, build_report, evaluator_markdown, primary_score, write_report
from pppkit.reporting.result import EvalResult

__all__ = [
    "METHOD_TITLES",
    "EvalOutcome",
    "EvalResult",
    "build_report",
    "check_known_objects",
    "data_record",
    "dataset_fingerprint",
    "describe_evaluation",
    "describe_line",
    "evaluate",
    "evaluate_net",
    "evaluator_markdown",
    "move_batch",
    "plot_learning_curve",
    "primary_score",
    "read_metric_series",
    "with_absolute_root",
    "write_report",
]
