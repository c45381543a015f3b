"""The main job (``make demo`` / ``pppkit-demo``): render → train PPP-Net on the CPU → evaluate → report.

Steps, all configured by ``conf/experiment/demo.yaml`` (Hydra overrides can be appended):

1. render the demo's simulated dataset with :func:`pppkit.data.write_dataset` (resumable);
2. evaluate the *untrained* network (the training run's initialisation, same seed);
3. train the full PPP-Net at the small CPU size for a fixed number of optimisation steps,
   validating on the validation split (drawn from the training frames) to choose the checkpoint;
4. evaluate the chosen checkpoint once on the test split (``report.md``, ``report.json``, BOP
   CSVs, pictures) and plot the learning curve (``learning_curve.png``);
5. print Patch-PnP and RANSAC-PnP ADD(-S) recall, untrained vs trained, and where everything is.

Usage::

    python -m pppkit.apps.demo [--out outputs/demo] [--steps 1500] [hydra overrides ...]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pppkit.apps.errors import exit_on_user_error
from pppkit.apps.verbosity import set_verbosity

__all__ = ["comparison_table", "main", "run_demo"]


def comparison_table(
    untrained: dict[str, Any], trained: dict[str, Any], methods: Sequence[str] = ("patch", "ransac")
) -> str:
    """Markdown table of mean ADD(-S) recall (%) at 0.02/0.05/0.1 d, untrained vs trained, per solver.

    Args:
        untrained, trained: ``report.json`` dicts of the two evaluations.
        methods: solvers (rows).

    Example:
        >>> r = lambda v: {"summary": {"patch": {"add_s@0.02d": 0, "add_s@0.05d": v / 2, "add_s@0.1d": v, "re_median": 9.0, "te_median": 0.01}}}
        >>> print(comparison_table(r(0.0), r(0.5), ["patch"]).splitlines()[2])
        | Patch-PnP | untrained | 0.0 | 0.0 | **0.0** | 9.0 | 1.0 |
    """
    from pppkit.reporting.report import METHOD_TITLES

    def cell(v: Any, scale: float = 100.0) -> str:
        return "–" if v is None else f"{scale * float(v):.1f}"

    lines = [
        "| solver | model | ADD(-S) 0.02d (%) | 0.05d (%) | 0.1d (%) | rot. err median (°) | trans. err median (cm) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for m in methods:
        for label, rep in (("untrained", untrained), ("trained", trained)):
            s = rep["summary"].get(m)
            if s is None:
                continue
            lines.append(
                f"| {METHOD_TITLES.get(m, m)} | {label} | {cell(s['add_s@0.02d'])} | {cell(s['add_s@0.05d'])} | "
                f"**{cell(s['add_s@0.1d'])}** | {cell(s['re_median'], 1.0)} | {cell(s['te_median'])} |"
            )
    return "\n".join(lines)


def _degrees(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f}°"


def _demo_markdown(cfg: Any, before: Any, trained: Any, timings: dict[str, float], pictures: dict[str, str]) -> str:
    """``demo.md``: the run's data, recipe, model and timings, the comparison table and the files.

    Args:
        cfg: the composed training config.
        before: the untrained network's :class:`~pppkit.reporting.EvalResult`.
        trained: the training run's result (its ``eval`` is the trained network's ``EvalResult``).
        timings: seconds per stage (``render_s``, ``eval_untrained_s``, ``train_and_eval_s``, ``total_s``).
        pictures: picture name → path.
    """
    after = trained.eval
    methods = list(cfg.pnp.methods)
    table = comparison_table(before.report, after.report, methods)
    primary = str(cfg.pnp.primary)
    summary_primary = after.report["summary"][primary]
    scene = dict(cfg.data.render.get("config") or {})
    return "\n".join(
        [
            "# pppkit demo: PPP-Net trained on the CPU",
            "",
            f"- objects: {list(cfg.data.objects)}, {cfg.data.render.num_frames} rendered frames "
            f"({cfg.data.render.train_fraction:.0%} for training, {cfg.data.val_fraction:.0%} of those for validation), "
            f"poses: {scene.get('rotation', 'uniform')}, {len(before.result.poses[primary]['obj_id'])} test ROIs",
            f"- training: {trained.global_step} steps (batch {cfg.data.batch_size}), {cfg.optim._target_.rsplit('.', 1)[-1]} "
            f"lr {cfg.optim.lr}, schedule {cfg.scheduler._target_.rsplit('.', 1)[-1]}, precision {cfg.trainer.precision}, "
            f"lr factors {dict(cfg.get('lr_factors') or {})}, Patch-PnP teacher steps {cfg.get('teacher', {}).get('steps', 0)}, "
            f"loss weights {dict(cfg.loss.pose)} / {dict(cfg.loss.geometry)}",
            f"- model selection: {after.report['info'].get('checkpoint_selected_by', 'n/a')}; the test split was evaluated once, after training",
            f"- model: {cfg.model._target_.rsplit('.', 1)[-1]}, branches {[k for k, v in cfg.model.branches.items() if v]} "
            f"(ResNet-{cfg.model_size.encoder_depth} of width {cfg.model_size.encoder_width}), "
            f"ROI {cfg.model.in_size} → {cfg.model.out_size}, decoder width {cfg.model.decoder.width}, "
            f"mask attention {cfg.model.mask_attention}, Patch-PnP {dict(cfg.model_size.pnp)}, "
            f"gradient into the maps x{cfg.model.pnp_grad:.3g}",
            f"- time: render {timings['render_s']:.0f} s, untrained eval {timings['eval_untrained_s']:.0f} s, "
            f"train + eval {timings['train_and_eval_s']:.0f} s, total {timings['total_s']:.0f} s",
            "",
            table,
            "",
            f"{primary} ADD(-S) recall at 0.1 d: untrained {100 * (before.score or 0):.1f} % → trained {100 * (after.score or 0):.1f} %; "
            f"median rotation error {_degrees(summary_primary.get('re_median'))}",
            "",
            f"- trained report: {after.files['report_md']}",
            f"- untrained report: {before.files['report_md']}",
            *(f"- {k}: {v}" for k, v in pictures.items()),
            f"- checkpoint: {trained.best_ckpt or trained.last_ckpt}",
            "",
        ]
    )


def _evaluate_untrained(cfg: Any, datamodule: Any, out: Path) -> Any:
    """Evaluate the training run's initialisation (seeded as :func:`~pppkit.apps.train.run_train` seeds it)."""
    import lightning as L

    from pppkit.apps.data import object_info
    from pppkit.config import instantiate_config
    from pppkit.reporting.evaluation import evaluate_net

    objects = object_info(datamodule)
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    untrained = instantiate_config(cfg.model).eval()
    return evaluate_net(untrained, datamodule, cfg.eval, cfg.pnp, out, objects=objects, meta={"model": "untrained"})


def _plot_curve(metrics_csv: Path, path: Path, primary: str) -> Path | None:
    """The learning curve of the training run (None when it logged nothing)."""
    from pppkit.reporting.curves import plot_learning_curve

    if not metrics_csv.is_file():
        return None
    plot_learning_curve(
        metrics_csv,
        path,
        val_key=f"val/{primary}/add_s@0.1d",
        title="pppkit demo: training loss and validation ADD(-S)@0.1d",
    )
    return path if path.is_file() else None


def run_demo(
    out_dir: str | Path = "outputs/demo",
    overrides: Sequence[str] = (),
    steps: int | None = None,
    threads: int | None = None,
) -> dict[str, Any]:
    """Run the demo end to end; returns a summary dict (also written to ``<out_dir>/demo.json``).

    Long because it is the demo's script: four numbered steps (render, untrained evaluation, train
    and evaluate, summary) with their progress lines and timings, in the order a user reads them.

    Args:
        out_dir: where the run goes (``train/``, ``untrained/``, ``demo.md``, ``demo.json``,
            ``learning_curve.png``).
        overrides: Hydra overrides applied after ``experiment=demo``.
        steps: optimisation steps (overrides ``trainer.max_steps``).
        threads: torch threads (default: every core; on a busy machine fewer threads than cores
            avoid the spin-waiting of oversubscribed OpenMP threads).
    """
    import torch
    from hydra import compose, initialize_config_module

    from pppkit.apps.data import build_datamodule, ensure_dataset
    from pppkit.apps.train import run_train

    torch.set_num_threads(threads or max(1, os.cpu_count() or 1))
    out = Path(out_dir)
    extra = list(overrides)
    if steps is not None:
        extra.append(f"trainer.max_steps={int(steps)}")
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        cfg = compose("train", ["experiment=demo", *extra])
    t_start = time.perf_counter()
    timings: dict[str, float] = {}

    print(
        f"[demo] 1/4 rendering {list(cfg.data.objects)} × {cfg.data.render.num_frames} frames into {cfg.data.root}",
        flush=True,
    )
    t0 = time.perf_counter()
    ensure_dataset(cfg.data)
    timings["render_s"] = time.perf_counter() - t0

    datamodule = build_datamodule(cfg.data, cfg.seed)
    print("[demo] 2/4 evaluating the untrained network (the training run's initialisation)", flush=True)
    t0 = time.perf_counter()
    before = _evaluate_untrained(cfg, datamodule, out / "untrained")
    timings["eval_untrained_s"] = time.perf_counter() - t0

    print(
        f"[demo] 3/4 training PPP-Net (full, small CPU size) for {cfg.trainer.max_steps} steps "
        f"(validation every {cfg.trainer.val_check_interval} steps chooses the checkpoint), then 4/4 evaluating it on the test split",
        flush=True,
    )
    t0 = time.perf_counter()
    trained = run_train(cfg, out / "train", datamodule=datamodule)
    timings["train_and_eval_s"] = time.perf_counter() - t0
    if trained.eval is None:
        raise RuntimeError("demo: training wrote no checkpoint to evaluate")
    after = trained.eval
    timings["total_s"] = time.perf_counter() - t_start

    pictures = {k: str(v) for k, v in after.files.items() if k in ("overlays", "sheet")}
    curve = _plot_curve(out / "train" / "logs" / "metrics.csv", out / "learning_curve.png", str(cfg.pnp.primary))
    if curve is not None:
        pictures["learning_curve"] = str(curve)
    md = _demo_markdown(cfg, before, trained, timings, pictures)
    out.mkdir(parents=True, exist_ok=True)
    (out / "demo.md").write_text(md, encoding="utf-8")
    summary = {
        "untrained": before.report["summary"],
        "trained": after.report["summary"],
        "timing_ms_per_roi": after.report["timing_ms_per_roi"],
        "gain_add_s@0.1d": (after.score or 0.0) - (before.score or 0.0),
        "global_step": trained.global_step,
        "timings_s": timings,
        "files": {"demo_md": str(out / "demo.md"), "trained_report": str(after.files["report_md"]), **pictures},
    }
    (out / "demo.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    print("\n" + md, flush=True)
    return summary


@exit_on_user_error(command="pppkit-demo")
def main(argv: Sequence[str] | None = None) -> None:
    """Console entry point ``pppkit-demo`` (= ``python -m pppkit.apps.demo`` = ``make demo``)."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", default="outputs/demo", help="output folder (default: outputs/demo)")
    parser.add_argument("--steps", type=int, default=None, help="optimisation steps (default: experiment/demo.yaml)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: every core)")
    parser.add_argument("--verbose", action="store_true", help="third-party INFO logging and warnings too")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. data.objects=[cup] optim.lr=5e-4")
    args = parser.parse_args(argv)
    set_verbosity(args.verbose)
    run_demo(args.out, args.overrides, args.steps, args.threads)


if __name__ == "__main__":
    main()
