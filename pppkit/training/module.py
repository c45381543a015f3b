"""LightningModule of any pose model: the paper's loss, a configurable optimizer and schedule, validation with both solvers."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import lightning as L
from torch import Tensor

from pppkit.config import plain, with_defaults
from pppkit.inference.checkpoint import load_checkpoint, net_from_checkpoint
from pppkit.inference.rois import METHODS, predict_rois
from pppkit.losses import GeometryLoss, PoseLoss, TranslationFitLoss
from pppkit.metrics import PoseEvaluator
from pppkit.models import PoseModel, PoseOutput
from pppkit.training.schedules import build_optimizer, build_scheduler
from pppkit.training.teacher import teacher_fraction, teacher_maps, teacher_samples

__all__ = ["PPPLitModule", "flatten_metrics", "metric_summary"]


def flatten_metrics(result: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """Flatten a nested metric dict into ``{"a/b/c": float}``, keeping finite-or-NaN numbers only.

    Example:
        >>> flatten_metrics({"patch": {"adds_0.1": 0.5, "n": 4}, "name": "x"}, "val/")
        {'val/patch/adds_0.1': 0.5, 'val/patch/n': 4.0}
    """
    flat: dict[str, float] = {}
    for key, value in result.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_metrics(value, name + "/"))
        elif isinstance(value, Tensor) and value.numel() == 1:
            flat[name] = float(value)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            flat[name] = float(value)
    return flat


class PPPLitModule(L.LightningModule):
    """A pose model trained end to end with the paper's loss (pose + geometry), validated with both solvers.

    The model comes built (Hydra instantiates ``cfg.model``); every other argument is plain data,
    saved as hyperparameters beside the composed ``model_config``, so a checkpoint is
    self-describing, rebuilds its model (:func:`~pppkit.inference.net_from_checkpoint`) and loads
    with ``torch.load(weights_only=True)``.

    Args:
        model: a :class:`~pppkit.models.PoseModel` (PPP-Net or a user's own).
        model_config: the config ``model`` was instantiated from (``_target_`` + arguments), stored
            in the checkpoint; None for a model built in Python (then tools that read the
            checkpoint must be given the model).
        objects: per-object facts the Predictor needs at inference, a list of dicts with
            ``obj_id``, ``name``, ``eta``, ``extents`` (3 floats, metres), ``diameter``, ``symmetric``.
        roi: the ROI geometry the model was trained with (:class:`~pppkit.geometry.RoiConfig`
            fields; the DataModule's), stored so that evaluation and the Predictor cut the same ROIs.
        optim: optimizer config, ``_target_`` + keyword arguments (``conf/optim``; default the
            paper's Adam, lr 1e-4).
        scheduler: learning-rate schedule config, ``_target_`` + keyword arguments + ``interval``
            (``conf/scheduler``; default the paper's StepLR, halved every 50 epochs); factories
            with a ``total_steps`` argument get the fit's optimisation steps.
        loss: ``{"pose": PoseLoss kwargs, "geometry": GeometryLoss kwargs}``; the pose loss
            applies to models with a learned PnP head, the normals term to models with normals.
        pnp: ``primary`` solver, ``methods`` evaluated and ``ransac`` kwargs of ``dense_ransac_pnp``;
            ``"patch"`` needs a learned PnP head.
        teacher: Patch-PnP teacher curriculum, ``{"steps": N}``: during the first N optimisation
            steps a share ``1 − step / N`` of the samples shows the model's head the ground-truth
            NOCS and normals inside the mask (:mod:`pppkit.training.teacher`); 0 (default, the
            paper) = off.
        lr_factors: learning-rate factor per child module of the model, ``{name: factor}`` (for
            PPP-Net ``pnp``, ``decoder``, ``heads``, ``encoders``, ``fusions``): each named part is
            its own optimizer parameter group at ``factor × lr``, scheduled like the rest. Patch-PnP
            learns best at a lower rate than the convolutional trunk (``{"pnp": 0.25}`` in the CPU demo).
        data: what the model is trained on, ``{"config": data config, "fingerprint": dataset
            fingerprint or None}`` (:func:`pppkit.reporting.provenance.data_record`); ``pppkit-eval``
            evaluates on it by default. None: not recorded.

    Logged: ``train/loss`` and every loss term ``train/<term>``; at validation ``val/loss``,
    ``val/<method>/...`` (ADD(-S) recall at 0.02/0.05/0.1 d, errors), ``val/normals/...`` and ``val/mask/...``.
    """

    def __init__(
        self,
        model: PoseModel,
        model_config: Mapping[str, Any] | None = None,
        objects: Sequence[Mapping[str, Any]] | None = None,
        roi: Mapping[str, Any] | None = None,
        optim: Mapping[str, Any] | None = None,
        scheduler: Mapping[str, Any] | None = None,
        loss: Mapping[str, Any] | None = None,
        pnp: Mapping[str, Any] | None = None,
        data: Mapping[str, Any] | None = None,
        teacher: Mapping[str, Any] | None = None,
        lr_factors: Mapping[str, float] | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(model, PoseModel):
            raise TypeError(
                f"model must be a pppkit.models.PoseModel (subclass it: docs/models.md, 'Bring your own model'), "
                f"got {type(model).__name__}"
            )
        hp = plain(
            {
                "model": None if model_config is None else dict(model_config),
                "objects": list(objects or []),
                "roi": None if roi is None else dict(roi),
                "optim": with_defaults(optim, PAPER_OPTIMIZER),
                "scheduler": with_defaults(scheduler, PAPER_SCHEDULER),
                "loss": {"pose": {}, "geometry": {}, "translation_fit": {}, **dict(loss or {})},
                "pnp": {"primary": "patch", "methods": list(METHODS), "ransac": {}, **dict(pnp or {})},
                "data": None if data is None else dict(data),
                "teacher": {"steps": 0, **dict(teacher or {})},
                "lr_factors": dict(lr_factors or {}),
            }
        )
        if hp["pnp"]["primary"] not in hp["pnp"]["methods"]:
            raise ValueError(f"pnp.primary {hp['pnp']['primary']!r} is not in pnp.methods {hp['pnp']['methods']}")
        if "patch" in hp["pnp"]["methods"] and not model.predicts_pose:
            raise ValueError(
                f"{type(model).__name__} has no learned PnP head, so pnp.methods cannot hold 'patch': use pnp=ransac"
            )
        self.save_hyperparameters(hp)
        self.net = model
        self.pose_loss = PoseLoss(**hp["loss"]["pose"])
        self.geometry_loss = GeometryLoss(**hp["loss"]["geometry"])
        self.translation_fit_loss = TranslationFitLoss(**hp["loss"]["translation_fit"])
        names = {int(o["obj_id"]): str(o["name"]) for o in hp["objects"]}
        self.val_metrics = PoseEvaluator(methods=tuple(hp["pnp"]["methods"]), object_names=names or None)

    @classmethod
    def from_checkpoint(
        cls, path: str, trust: str | Sequence[str] | None = (), map_location: str = "cpu"
    ) -> PPPLitModule:
        """The module a ``pppkit-train`` checkpoint stores: its model rebuilt (trusted targets only) with its weights.

        Lightning's ``load_from_checkpoint`` would pass the stored model *config* where the
        module takes a model; this rebuilds the model first
        (:func:`~pppkit.inference.net_from_checkpoint`, ``trust`` as there) and restores the
        other hyper-parameters (objects, ROI, optimizer, losses, solvers, ...) as they were.

        Example::

            module = PPPLitModule.from_checkpoint("outputs/train/<run>/checkpoints/best.ckpt")
            lightning.Trainer(accelerator="cpu").validate(module, datamodule=dm)
        """
        ckpt = load_checkpoint(path, map_location=map_location)
        hp = dict(ckpt["hyper_parameters"])
        net = net_from_checkpoint(ckpt, trust, source=str(path))
        return cls(model=net, model_config=hp.pop("model"), **hp)

    # ------------------------------------------------------------------ forward / loss
    def forward(self, batch: Mapping[str, Tensor], teacher: Tensor | None = None) -> PoseOutput:
        """The model on a batch; ``teacher`` (B,) bool: samples whose head sees the ground-truth maps.

        The dense outputs stay the predicted ones either way (:func:`~pppkit.training.teacher_maps`).
        """
        if teacher is None:
            return self.net(batch)
        self.net.check_inputs(batch)
        maps = self.net.maps(batch)
        pose = self.net.head(teacher_maps(maps, batch, teacher), batch)
        return maps._replace(rot6d=pose.rot6d, R_allo=pose.R_allo, site=pose.site)

    def compute_loss(self, out: PoseOutput, batch: Mapping[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        """Paper loss: L_R (symmetry-aware point matching) + L_center + L_z + L_mask + L_normals + L_xyz.

        The pose terms apply where the model has a learned PnP head, the normals term where it predicts normals.
        """
        total, terms = self.geometry_loss(
            out.mask_logits, out.nocs, out.normals, batch["mask"], batch["nocs"], batch["normals"]
        )
        if out.R_allo is not None:
            pose_total, pose_terms = self.pose_loss(
                out.R_allo,
                batch["R_allo"],
                out.site,
                batch["site"],
                batch["points"],
                batch["extents"],
                batch.get("sym_R"),
            )
            total, terms = total + pose_total, {**pose_terms, **terms}
        if self.translation_fit_loss.weight > 0:
            terms["t_fit"] = self.translation_fit_loss(out.nocs, batch)
            total = total + self.translation_fit_loss.weight * terms["t_fit"]
        return total, terms

    def training_step(self, batch: Mapping[str, Tensor], batch_idx: int) -> Tensor:
        fraction = teacher_fraction(self.global_step, int(self.hparams["teacher"]["steps"]))
        use = None
        if fraction > 0.0 and self.net.predicts_pose:
            use = teacher_samples(batch["quad"].shape[0], fraction, seed=self.global_step)
        out = self(batch, use)
        total, terms = self.compute_loss(out, batch)
        B = batch["quad"].shape[0]
        self.log("train/loss", total, prog_bar=True, batch_size=B)
        self.log_dict({f"train/{k}": v.detach() for k, v in terms.items()}, batch_size=B)
        self.log("lr", self.optimizers().param_groups[0]["lr"], batch_size=B)
        return total

    # ------------------------------------------------------------------ validation
    def validation_step(self, batch: Mapping[str, Tensor], batch_idx: int) -> None:
        pnp = self.hparams["pnp"]
        pred = predict_rois(self.net, batch, pnp["methods"], pnp["ransac"])
        total, _ = self.compute_loss(pred.output, batch)
        B = batch["quad"].shape[0]
        self.log("val/loss", total, sync_dist=True, batch_size=B)
        for method, res in pred.poses.items():
            self.val_metrics.update(
                method,
                batch["obj_id"],
                res.R,
                res.t,
                res.success,
                batch["R"],
                batch["t"],
                batch["points"],
                batch["diameter"],
                batch["symmetric"],
                batch["sym_R"],
                batch["sym_t"],
                batch["K"],
            )
        if pred.output.normals is not None:
            self.val_metrics.update_normals(batch["obj_id"], pred.output.normals, batch["normals"], batch["mask"])
        self.val_metrics.update_masks(batch["obj_id"], pred.output.mask_logits.sigmoid(), batch["mask"])

    def on_validation_epoch_end(self) -> None:
        # PoseEvaluator is a torchmetrics Metric: compute() gathers the states of all ranks, so
        # every rank logs the same global values (no sync_dist needed).
        summary = metric_summary(self.val_metrics.compute())
        self.log_dict({f"val/{k}": v for k, v in summary.items()}, sync_dist=False)
        self.val_metrics.reset()

    # ------------------------------------------------------------------ optimisation
    def parameter_groups(self) -> list[dict[str, Any]]:
        """Optimizer parameter groups: the network's parts named in ``lr_factors`` at their factor × lr, the rest at lr."""
        factors = self.hparams["lr_factors"]
        children = dict(self.net.named_children())
        unknown = sorted(set(factors) - set(children))
        if unknown:
            raise ValueError(
                f"lr_factors names {unknown}, not parts of {type(self.net).__name__}; its parts are {sorted(children)}"
            )
        lr = float(self.hparams["optim"]["lr"])
        groups = [{"params": list(children[name].parameters()), "lr": lr * float(f)} for name, f in factors.items()]
        rest = [p for name, child in children.items() if name not in factors for p in child.parameters()]
        return [{"params": rest}, *groups]

    def configure_optimizers(self) -> dict[str, Any]:
        optimizer = build_optimizer(self.hparams["optim"], self.parameter_groups())
        total = int(self.trainer.estimated_stepping_batches) if self._trainer is not None else 1
        return {
            "optimizer": optimizer,
            "lr_scheduler": build_scheduler(self.hparams["scheduler"], optimizer, max(1, total)),
        }


#: The paper's recipe (Adam, lr 1e-4; lr halved every 50 epochs), used for keys a config leaves out.
PAPER_OPTIMIZER = {"_target_": "torch.optim.Adam", "lr": 1e-4, "betas": [0.9, 0.999], "weight_decay": 0.0}
PAPER_SCHEDULER = {"_target_": "torch.optim.lr_scheduler.StepLR", "step_size": 50, "gamma": 0.5, "interval": "epoch"}


def metric_summary(result: Mapping[str, Any]) -> dict[str, float]:
    """Scalars to log from ``PoseEvaluator.compute()``: each solver's mean over objects, the normal errors and the mask head's figures.

    Keys ``<method>/<figure>`` (e.g. ``patch/add_s@0.1d``, ``ransac/re_median``), ``normals/<figure>``
    and ``mask/<figure>`` (e.g. ``mask/iou``); NaN figures (no successful estimate, no normals head) are left out.

    Example:
        >>> metric_summary({"methods": {"patch": {"objects": {}, "mean": {"add_s@0.1d": 0.25, "re_mean": float("nan")}}},
        ...                 "normals": {"objects": {}, "all": {"pixels": 0, "mean": float("nan")}}})
        {'patch/add_s@0.1d': 0.25, 'normals/pixels': 0.0}
    """
    flat = {f"{m}/{k}": v for m, r in result["methods"].items() for k, v in flatten_metrics(r["mean"]).items()}
    flat.update({f"normals/{k}": v for k, v in flatten_metrics(result["normals"]["all"]).items()})
    flat.update({f"mask/{k}": v for k, v in flatten_metrics(result.get("masks", {}).get("all", {})).items()})
    return {k: v for k, v in flat.items() if not math.isnan(v)}
