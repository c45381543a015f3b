"""Hydra entry points: ``pppkit-train``, ``pppkit-eval``, ``pppkit-render``, ``pppkit-export``.

The configs live inside the package (``pppkit/conf``, found as ``pkg://pppkit.conf``), so the
commands work the same from the repository and from an installed wheel. Add your own config
directories with Hydra's search path, e.g. ``hydra.searchpath=[file:///abs/my_conf]``: a file
``my_conf/model/mynet.yaml`` is then selectable as ``model=mynet``.

Examples (shell)::

    pppkit-render data.objects=[cup] data.render.num_frames=200
    pppkit-train experiment=demo
    pppkit-train -m model=pppnet,rgb,polar_rgb data.objects=[cup],[can]
    pppkit-eval ckpt=outputs/train/<run>/checkpoints/best.ckpt          # on the run's own data
    pppkit-eval ckpt=... data=layout data.root=/data/ppp data.objects=[cup]  # on other data
    pppkit-export ckpt=outputs/train/<run>/checkpoints/best.ckpt        # pppnet.onnx + pppnet.pt2
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from pppkit._errors import UserError
from pppkit.apps.errors import exit_on_user_error
from pppkit.apps.verbosity import quiet_unless_verbose

__all__ = ["CONFIG_PATH", "train", "evaluate", "render", "export"]

CONFIG_PATH = "pkg://pppkit.conf"


def _run_dir() -> Path:
    return Path(HydraConfig.get().runtime.output_dir)


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="train")
@exit_on_user_error(command="pppkit-train")
@quiet_unless_verbose
def train(cfg: DictConfig) -> float | None:
    """Train PPP-Net (``conf/train.yaml``); returns the best monitored metric (for sweepers)."""
    from lightning.pytorch.utilities.rank_zero import rank_zero_only

    from pppkit.apps.summary import emit_summary, route_lightning_logs_to_root, train_summary
    from pppkit.apps.train import run_train

    route_lightning_logs_to_root()
    outcome = run_train(cfg, _run_dir())
    if rank_zero_only.rank == 0:  # one summary, not one per DDP process
        emit_summary(train_summary(outcome))
    return outcome.best_score


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="eval")
@exit_on_user_error(command="pppkit-eval")
@quiet_unless_verbose
def evaluate(cfg: DictConfig) -> float | None:
    """Evaluate a checkpoint (``conf/eval.yaml``); returns the primary solver's mean ADD(-S) recall at 0.1 d."""
    from pppkit.apps.evaluate import run_eval
    from pppkit.apps.summary import emit_summary, eval_summary, route_lightning_logs_to_root

    if cfg.get("model") is not None:
        raise UserError(
            "pppkit-eval takes the model from the checkpoint (ckpt=...): drop the model=... override "
            "(data.*, pnp.* and eval.* overrides apply)"
        )
    route_lightning_logs_to_root()
    outcome = run_eval(cfg, _run_dir(), overrides=list(HydraConfig.get().overrides.task))
    emit_summary(eval_summary(outcome))
    return outcome.score


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="render")
@exit_on_user_error(command="pppkit-render")
@quiet_unless_verbose
def render(cfg: DictConfig) -> None:
    """Render a simulated dataset in the on-disk layout (``conf/render.yaml``)."""
    from pppkit.apps.data import run_render

    run_render(cfg)


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="export")
@exit_on_user_error(command="pppkit-export")
@quiet_unless_verbose
def export(cfg: DictConfig) -> None:
    """Export a checkpoint as ONNX / ``torch.export`` graphs (``conf/export.yaml``)."""
    from pppkit.apps.export import run_export

    run_export(cfg, _run_dir())
