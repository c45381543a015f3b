"""The pose-model interface: what pppkit's training, evaluation, export and Predictor need of a model.

A pose model maps a batch of ROIs (the batch keys of :data:`POSE_INPUT_KEYS`) to a
:class:`PoseOutput`: dense maps on the ``out_size`` grid (mask logits and NOCS always, normals
where the model has a normals head) and, where it has a learned PnP head, the allocentric
rotation and SITE. Everything above the model — the losses, pose decoding, RANSAC-PnP on the
predicted NOCS, the evaluator, ONNX export and the :class:`~pppkit.inference.Predictor` — reads
only this interface, so a user's own model is trained, evaluated, exported and served like
PPP-Net.

:class:`PoseModel` is a small base class rather than a ``typing.Protocol``: the input checks and
the pose decoding are the same for every model and live here once, and ``forward`` is fixed as
``head(maps(batch))`` so that consumers can time the two stages (network vs learned PnP) and the
training curriculum can show the head other maps than the predicted ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

from torch import Tensor, nn

from pppkit._checks import check_positive_int, check_shape
from pppkit.geometry import allocentric_to_egocentric, site_decode

__all__ = ["POSE_INPUT_KEYS", "PoseModel", "PoseOutput"]

#: Batch keys a pose model may read, with their shapes (``B`` ROIs, ``C`` colour channels, ``S``
#: the ROI side ``in_size``, ``s`` the output side ``out_size``):
#: ``quad (B, 4, C, S, S)`` linear polarised ROI (0, 45, 90, 135°); ``eta (B,)`` refractive index
#: of each ROI's object; ``coords2d (B, coord_channels, s, s)`` 2D coordinate map;
#: ``extents (B, 3)`` model extents in metres; ``K_roi (B, 3, 3)`` intrinsics of the ROI. An
#: optional ``interfaces (B,)`` int64 (surfaces the light crossed: 4 for a thin-walled glass
#: vessel) is in every batch pppkit makes; models with physical priors pass it to ``PolarPriors``.
POSE_INPUT_KEYS: tuple[str, ...] = ("quad", "eta", "coords2d", "extents", "K_roi")


class PoseOutput(NamedTuple):
    """A pose model's output; optional fields are None where the model lacks the head.

    Attributes:
        mask_logits: :math:`(B, 1, s, s)` visible-mask logits.
        nocs: :math:`(B, 3, s, s)` normalised object coordinates in [0, 1] (RANSAC-PnP's correspondences).
        normals: :math:`(B, 3, s, s)` unit camera-frame normals, or None (no normals head).
        rot6d: :math:`(B, 6)` allocentric 6D rotation, or None (no learned PnP head).
        R_allo: :math:`(B, 3, 3)` allocentric rotation, or None.
        site: :math:`(B, 3)` scale-invariant translation (δx, δy, δz), or None.
        priors: the physical priors the model computed (:class:`~pppkit.polar.PolarPriorsResult`),
            or None; read by the evaluation pictures only.
    """

    mask_logits: Tensor
    nocs: Tensor
    normals: Tensor | None = None
    rot6d: Tensor | None = None
    R_allo: Tensor | None = None
    site: Tensor | None = None
    priors: Any = None


class PoseModel(nn.Module):
    """Base class of the pose models pppkit trains, evaluates, exports and serves.

    A subclass calls ``super().__init__(in_size, out_size, ...)`` and implements :meth:`maps`
    (the dense stage) and, if it has a learned PnP head, :meth:`head`; it does not override
    :meth:`forward`. It declares what it predicts with ``normals`` and ``pose`` so that every
    consumer knows before running it which losses, solvers and exported outputs apply.

    Args:
        in_size: ROI side ``S`` the model reads.
        out_size: side ``s`` of the dense outputs (and of ``coords2d``).
        image_channels: colour channels ``C`` of ``quad`` (3 RGB, 1 mono).
        coord_channels: channels of ``coords2d``.
        normals: whether :meth:`maps` predicts normals.
        pose: whether :meth:`head` predicts the pose (a learned PnP head); without one, pppkit
            solves the pose with RANSAC-PnP on the predicted NOCS only.

    Example:
        >>> import torch
        >>> class MeanNocs(PoseModel):
        ...     def __init__(self):
        ...         super().__init__(in_size=8, out_size=4, normals=False, pose=False)
        ...         self.conv = nn.Conv2d(12, 4, 1)
        ...     def maps(self, batch):
        ...         x = nn.functional.adaptive_avg_pool2d(batch["quad"].flatten(1, 2), 4)
        ...         y = self.conv(x)
        ...         return PoseOutput(mask_logits=y[:, :1], nocs=y[:, 1:].sigmoid())
        >>> batch = {"quad": torch.rand(2, 4, 3, 8, 8), "eta": torch.full((2,), 1.5),
        ...          "coords2d": torch.zeros(2, 2, 4, 4), "extents": torch.full((2, 3), 0.1),
        ...          "K_roi": torch.eye(3).expand(2, 3, 3)}
        >>> out = MeanNocs()(batch)
        >>> out.nocs.shape, out.normals, out.R_allo
        (torch.Size([2, 3, 4, 4]), None, None)
    """

    def __init__(
        self,
        in_size: int,
        out_size: int,
        *,
        image_channels: int = 3,
        coord_channels: int = 2,
        normals: bool = True,
        pose: bool = True,
    ) -> None:
        super().__init__()
        for name, value in (("in_size", in_size), ("out_size", out_size), ("image_channels", image_channels)):
            check_positive_int(value, name)
        if isinstance(coord_channels, bool) or not isinstance(coord_channels, int) or coord_channels < 0:
            raise ValueError(f"coord_channels must be an int >= 0, got {coord_channels!r}")
        self.in_size, self.out_size = in_size, out_size
        self.image_channels, self.coord_channels = image_channels, coord_channels
        self.predicts_normals, self.predicts_pose = bool(normals), bool(pose)

    def maps(self, batch: Mapping[str, Tensor]) -> PoseOutput:
        """The dense stage: mask logits, NOCS, normals (or None) and the priors (or None); no pose."""
        raise NotImplementedError(f"{type(self).__name__} must implement maps(batch) -> PoseOutput")

    def head(self, maps: PoseOutput, batch: Mapping[str, Tensor]) -> PoseOutput:
        """The learned PnP stage: ``maps`` with ``rot6d``, ``R_allo`` and ``site`` filled in.

        ``maps`` may differ from what :meth:`maps` predicted (the training curriculum shows the
        head ground-truth maps for some samples). The default, for a model without a learned
        PnP head, returns ``maps`` unchanged.
        """
        if self.predicts_pose:
            raise NotImplementedError(f"{type(self).__name__} declares pose=True but does not implement head()")
        return maps

    def forward(self, batch: Mapping[str, Tensor]) -> PoseOutput:
        """:meth:`head` of :meth:`maps`, after :meth:`check_inputs`.

        Args:
            batch: a mapping with the keys of :data:`POSE_INPUT_KEYS` (more keys are ignored).

        Returns:
            :class:`PoseOutput`.
        """
        self.check_inputs(batch)
        return self.head(self.maps(batch), batch)

    def check_inputs(self, batch: Mapping[str, Tensor]) -> None:
        """Raise ``ValueError`` naming the key unless ``batch`` holds every input of :data:`POSE_INPUT_KEYS` in its shape."""
        missing = [k for k in POSE_INPUT_KEYS if k not in batch]
        if missing:
            raise ValueError(f"batch: missing {missing}; a pose model reads {list(POSE_INPUT_KEYS)}")
        S, s = self.in_size, self.out_size
        quad = check_shape(batch["quad"], "quad", ("B", 4, self.image_channels, S, S))
        B = quad.shape[0]
        eta = batch["eta"]
        if isinstance(eta, Tensor) and eta.shape != (B,):
            raise ValueError(f"eta must be a float or ({B},), got {tuple(eta.shape)}")
        check_shape(batch["coords2d"], "coords2d", (B, self.coord_channels, s, s))
        check_shape(batch["extents"], "extents", (B, 3))
        check_shape(batch["K_roi"], "K_roi", (B, 3, 3))

    def decode_pose(self, out: PoseOutput, K: Tensor, roi_center: Tensor, roi_size: Tensor) -> tuple[Tensor, Tensor]:
        """Egocentric pose from the learned head's allocentric rotation and SITE.

        Args:
            out: the model's :class:`PoseOutput` (with ``R_allo`` and ``site``).
            K: :math:`(B, 3, 3)` full-image intrinsics.
            roi_center: :math:`(B, 2)` ROI centre (u, v) in full-image pixels.
            roi_size: :math:`(B,)` ROI side in full-image pixels.

        Returns:
            ``(R (B, 3, 3), t (B, 3))`` egocentric, metres.

        Raises:
            ValueError: the model has no learned PnP head (solve with RANSAC-PnP instead).
        """
        if out.R_allo is None or out.site is None:
            raise ValueError(
                f"{type(self).__name__} has no learned PnP head (R_allo/site are None): solve the pose with "
                "RANSAC-PnP on its NOCS (methods=['ransac'], pnp=ransac)"
            )
        t = site_decode(out.site, K, roi_center, roi_size, self.out_size)
        return allocentric_to_egocentric(out.R_allo, t), t
