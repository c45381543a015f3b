"""LightningDataModule over :class:`PolarPoseDataset` / :class:`BopPolarDataset` (on disk) or :class:`SimulatedPolarDataset`."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import torch
from lightning.pytorch import LightningDataModule

from pppkit.geometry import RoiConfig
from pppkit.sim import Camera

from .augment import PhotometricAugment
from .bop import bop_split
from .bop_dataset import BopPolarDataset
from .cache import FrameCache
from .datasets import PolarPoseDataset, SimulatedPolarDataset
from .prefetch import PrefetchLoader
from .sampling import EpochSampler
from .splits import extra_train_ids, load_split, with_extra_train, with_validation

__all__ = ["PolarDataModule"]


class PolarDataModule(LightningDataModule):
    """Train/val/test loaders yielding the batch dicts of ``docs/architecture.md``.

    With ``root`` set, reads the on-disk layout (``split.json``: train / val / test). Validation
    uses the ``"val"`` frames, drawn from the training frames and disjoint from the frames fitted
    and from test; for a ``split.json`` without ``"val"`` (real data) they are derived from the
    training frames by the same hash rule (:func:`~pppkit.data.splits.with_validation`,
    ``val_fraction``) and left out of fitting. With ``root=None``, renders on the fly
    (``train_length`` / ``val_length`` / ``test_length`` samples, disjoint seeds).

    Args:
        root: dataset folder or ``None`` for the on-the-fly simulator.
        objects: object names (folders on disk / zoo names or mesh configs for the simulator).
        roi: the ROI geometry (:class:`~pppkit.geometry.RoiConfig` or a mapping of its fields, the
            config node ``data.roi``): input side and output map side (paper 256 / 64; CPU 128 /
            32), padding, dynamic zoom-in at training and test-time box jitter. Default ``RoiConfig()``.
        batch_size / val_batch_size: loader batch sizes (``val_batch_size`` defaults to ``batch_size``).
        num_workers: loader workers; pin_memory: pinned host memory (only when CUDA is available).
        seed: seed of shuffling, augmentation and simulated scenes.
        test_bbox: ``"gt"`` or ``"pred"`` (``pred_bbox.json``) boxes at validation/test.
        test_detections: with ``test_bbox="pred"``, a BOP detections JSON used instead of
            ``pred_bbox.json`` (see :class:`~pppkit.data.PolarPoseDataset`).
        num_points: model points per object.
        val_split: on-disk split used for validation: ``"val"`` (default) or ``"test"`` (warns: choosing
            the checkpoint on the test split biases the test results).
        val_fraction: fraction of the training frames held out for validation where ``split.json``
            has no ``"val"``, in ``[0, 1)``.
        train_length / val_length / test_length: simulator sizes.
        camera / scene: simulator camera (``Camera`` or mapping; ``scale`` key resamples the default) and
            :class:`~pppkit.sim.SceneConfig` mapping.
        persistent_workers: keep loader workers alive between epochs.
        prefetch_batches: with ``num_workers=0``, batches a background thread of this process
            prepares ahead of the step (:class:`~pppkit.data.prefetch.PrefetchLoader`: loading
            off the critical path without a worker process; 0 = off, the same batches either way).
        test_min_visib_fract: on-disk validation/test instances less visible than this are left out
            (BOP's ``visib_gt_min``, 0.1), so pppkit's recalls count the targets BOP counts.
        etas: the refractive index the priors get (``batch["eta"]``, the objects' ``eta``) instead of
            each object's own (``models_info.json`` / the zoo), at training, validation and test: one
            float for every object, or a mapping object name -> η; None = each object's own. On-disk data only.
        augment: photometric augmentation of the training samples only: a mapping of
            :class:`~pppkit.data.augment.PhotometricAugment` keys (``gain``, ``white_balance``,
            ``shot_noise``, ``read_noise``, ``bits``, ``prob``), or ``None`` for none.
        cache_bytes: byte budget of the in-memory cache of decoded frames shared by the on-disk
            train and val datasets (0 = off; :class:`~pppkit.data.cache.FrameCache`). With
            ``num_workers > 0`` each worker gets ``cache_bytes // num_workers`` and keeps its cache
            across epochs only with ``persistent_workers`` (otherwise the cache is refilled every
            epoch and brings nothing); with ``num_workers=0`` it lives in the main process.
        layout: ``"pppkit"`` (``root/split.json``, one folder per object) or ``"bop"`` (a BOP
            dataset read by :class:`~pppkit.data.BopPolarDataset`: several objects per frame, mm).
        bop: with ``layout="bop"``, :func:`~pppkit.data.bop_split`'s ``train_split``,
            ``test_split`` and ``targets_file``.
        extra_train_frames: train also on the first this many extra training frames of each
            object (``split.json``'s ``"extra_train"``, rendered by
            :func:`~pppkit.data.write_dataset` with ``extra_train_frames``); validation and test
            keep the base frames, so a larger training set is scored on the same test frames.

    Example:
        >>> dm = PolarDataModule(None, ["can"], roi={"in_size": 32, "out_size": 8}, batch_size=2, num_workers=0,
        ...                      train_length=2, val_length=2, camera={"scale": 0.2})
        >>> dm.setup("fit")
        >>> batch = next(iter(dm.train_dataloader()))
        >>> batch["quad"].shape, batch["mask"].shape
        (torch.Size([2, 4, 3, 32, 32]), torch.Size([2, 1, 8, 8]))
    """

    def __init__(
        self,
        root: str | None = None,
        objects: Sequence[Any] | str | None = None,
        roi: RoiConfig | Mapping[str, Any] | None = None,
        batch_size: int = 8,
        num_workers: int = 2,
        pin_memory: bool = True,
        seed: int = 0,
        test_bbox: str = "gt",
        test_detections: str | None = None,
        num_points: int = 1000,
        val_split: str = "val",
        train_length: int = 1000,
        val_length: int = 200,
        test_length: int = 200,
        camera: Camera | Mapping[str, Any] | None = None,
        scene: Mapping[str, Any] | None = None,
        val_batch_size: int | None = None,
        persistent_workers: bool = False,
        test_min_visib_fract: float = 0.1,
        val_fraction: float = 0.1,
        cache_bytes: int = 4 * 2**30,
        augment: Mapping[str, Any] | None = None,
        etas: float | Mapping[str, float] | None = None,
        layout: str = "pppkit",
        bop: Mapping[str, Any] | None = None,
        extra_train_frames: int = 0,
        prefetch_batches: int = 2,
    ) -> None:
        super().__init__()
        if layout not in ("pppkit", "bop"):
            raise ValueError(f"layout must be 'pppkit' (split.json, one folder per object) or 'bop', got {layout!r}")
        self.layout, self.bop = layout, dict(bop or {})
        extra_train_ids(extra_train_frames)  # checks the count
        if extra_train_frames and root is None:
            raise ValueError(
                "extra_train_frames: extra training frames are frames of an on-disk dataset "
                "(root=None simulates on the fly: set train_length)"
            )
        self.extra_train_frames = int(extra_train_frames)
        if etas is not None and root is None:
            raise ValueError(
                "etas: the refractive-index override applies to on-disk datasets (root=None simulates on the fly)"
            )
        values = [etas] if isinstance(etas, (int, float)) else list((etas or {}).values())
        if any(not float(v) > 1.0 for v in values):
            raise ValueError(f"etas: refractive indices must be > 1, got {etas!r}")
        self.etas = etas
        if val_split not in ("val", "test"):
            raise ValueError(f"val_split must be 'val' or 'test', got {val_split!r}")
        if val_split == "test":
            warnings.warn(
                "PolarDataModule(val_split='test'): validation, and so the checkpoint choice, uses the TEST "
                "split; test results chosen this way are biased upwards. Use val_split='val' for honest numbers.",
                UserWarning,
                stacklevel=2,
            )
        if not 0.0 <= val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
        self.root = root
        self.objects = list(objects) if isinstance(objects, Sequence) and not isinstance(objects, str) else objects
        self.batch_size = int(batch_size)
        self.val_batch_size = int(val_batch_size) if val_batch_size is not None else self.batch_size
        self.num_workers, self.pin_memory, self.seed = (
            int(num_workers),
            bool(pin_memory),
            int(seed),
        )
        self.roi = RoiConfig.from_any(roi)
        self.in_size, self.out_size = self.roi.in_size, self.roi.out_size
        self.num_points = int(num_points)
        self.test_bbox, self.val_split = test_bbox, val_split
        self.test_detections = None if test_detections is None else str(test_detections)
        self.lengths = {
            "train": int(train_length),
            "val": int(val_length),
            "test": int(test_length),
        }
        self.camera = Camera.from_any(camera)
        self.scene = dict(scene) if scene is not None else None
        self.persistent_workers = bool(persistent_workers)
        if isinstance(prefetch_batches, bool) or not isinstance(prefetch_batches, int) or prefetch_batches < 0:
            raise ValueError(f"prefetch_batches must be an int >= 0 (0 = off), got {prefetch_batches!r}")
        self.prefetch_batches = prefetch_batches
        self.test_min_visib_fract = float(test_min_visib_fract)
        self.augment = PhotometricAugment.from_any(augment)
        self.val_fraction = float(val_fraction)
        # one cache for train and val (the test split is read once); per worker process with workers
        self.cache = FrameCache(int(cache_bytes) // max(1, self.num_workers))
        self.datasets: dict[str, Any] = {}

    def _make(self, stage: str) -> Any:
        train = stage == "train"
        if self.root is None:
            offset = {"train": 0, "val": 1, "test": 2}[stage]
            return SimulatedPolarDataset(
                self.objects,
                self.lengths[stage],
                seed=self.seed * 3 + offset,
                camera=self.camera,
                config=self.scene,
                train=train,
                augment=self.augment if train else None,
                num_points=self.num_points,
                **asdict(self.roi),
            )
        split = "train" if train else (self.val_split if stage == "val" else "test")
        bop = self.layout == "bop"
        split_data = bop_split(self.root, **self.bop) if bop else load_split(self.root)
        names = [self.objects] if isinstance(self.objects, str) else self.objects
        ids = with_extra_train(with_validation(split_data, self.val_fraction), self.extra_train_frames, names)[split]
        etas = self.etas
        if isinstance(etas, (int, float)) and not bop:  # one index for every object of the split
            etas = {str(name): float(etas) for name in (names or ids)}
        dataset, extra = (BopPolarDataset, self.bop) if bop else (PolarPoseDataset, {})
        return dataset(
            self.root,
            ids,
            self.objects,
            etas=etas,
            train=train,
            bbox="gt" if train else self.test_bbox,
            detections=None if train else self.test_detections,
            seed=self.seed,
            min_visib_fract=0.0 if train else self.test_min_visib_fract,
            augment=self.augment if train else None,
            cache_bytes=self.cache if stage != "test" else 0,
            num_points=self.num_points,
            **extra,
            **asdict(self.roi),
        )

    def setup(self, stage: str | None = None) -> None:
        """Create the datasets the stage needs (``fit``: train + val; ``validate``; ``test``; ``predict``)."""
        wanted = {
            "fit": ("train", "val"),
            "validate": ("val",),
            "test": ("test",),
            "predict": ("test",),
            None: ("train", "val", "test"),
        }[stage]
        for name in wanted:
            if name not in self.datasets:
                self.datasets[name] = self._make(name)

    def _loader(self, name: str) -> PrefetchLoader:
        if name not in self.datasets:
            self.setup({"train": "fit", "val": "validate", "test": "test"}[name])
        generator = torch.Generator().manual_seed(self.seed + {"train": 0, "val": 1, "test": 2}[name])
        train = name == "train"
        return PrefetchLoader(
            self.datasets[name],
            batch_size=self.batch_size if train else self.val_batch_size,
            # training order and augmentation are functions of (seed, epoch): exact on resume
            sampler=EpochSampler(len(self.datasets[name]), self.seed) if train else None,
            num_workers=self.num_workers,
            pin_memory=self.pin_memory and torch.cuda.is_available(),
            generator=generator,
            drop_last=False,
            persistent_workers=self.persistent_workers and self.num_workers > 0,
            prefetch_batches=self.prefetch_batches,
        )

    def object_info(self) -> list[dict[str, Any]]:
        """Per-object facts of the datasets set up so far (obj_id, name, eta, extents, diameter, symmetric)."""
        if not self.datasets:
            self.setup("fit")
        metas: dict[int, Any] = {}
        for ds in self.datasets.values():
            metas.update(ds.metas)
        return [m.summary() for m in sorted(metas.values(), key=lambda m: m.obj_id)]

    def train_dataloader(self) -> PrefetchLoader:
        return self._loader("train")

    def val_dataloader(self) -> PrefetchLoader:
        return self._loader("val")

    def test_dataloader(self) -> PrefetchLoader:
        return self._loader("test")

    def predict_dataloader(self) -> PrefetchLoader:
        return self._loader("test")
