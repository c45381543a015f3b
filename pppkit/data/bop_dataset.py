"""ROI samples from a BOP-layout dataset: several objects per frame, mm, the polarised images as a modality folder.

A BOP scene folder is read like an object folder of pppkit's layout (:class:`PolarPoseDataset`
does the reading and the samples); only the split, the units, the scene ids, the object names and
the test targets differ::

    root/
      models/models_info.json, obj_{obj_id:06d}.ply      mm (BOP)
      test_targets_bop19.json                            the test instances (BOP toolkit)
      <split>/<scene_id:06d>/
        pol/{im_id:06d}_{0,45,90,135}.png                the four polarised images (8 or 16 bit)
        mask_visib/, gt_normals_visib/, gt_nocs_visib/   {im_id:06d}_{gt_id:06d}.png (pppkit-annotate)
        scene_gt.json (mm), scene_camera.json, scene_gt_info.json
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pppkit.io import load_models_info

from .bop import BOP_TARGETS, bop_split, load_bop_targets
from .datasets import PolarPoseDataset
from .splits import with_validation

__all__ = ["BopPolarDataset"]


class BopPolarDataset(PolarPoseDataset):
    """ROI samples of a BOP-layout dataset with polarised images (layout in the module docstring).

    Args:
        root: the BOP dataset folder.
        split: ``"train"`` (every image of ``train_split``, less the validation frames), ``"val"``
            (those frames: :func:`~pppkit.data.splits.with_validation` with ``val_fraction``),
            ``"test"`` (the images of ``targets_file`` in ``test_split``), or a mapping scene folder
            (``"test/000001"``) -> image ids.
        objects: object names (``models_info``'s ``name``) or ids to keep (default: all).
        train_split / test_split: the split folders of the training and test scenes.
        targets_file: the targets file under ``root``: in ``test_split`` only its instances are
            samples (``None`` or absent: every instance).
        val_fraction: of the training images, for ``split="val"``.
        etas: one refractive index for every object, or a mapping name -> η (default: ``models_info``'s
            ``eta``, else the zoo's by name).
        **kwargs: the other options of :class:`PolarPoseDataset` (ROI sizes, ``bbox``, ``detections``,
            ``min_visib_fract``, ``cache_bytes``, ...); ``scene_gt_unit`` is mm.

    Samples carry the scene folder's id as ``scene_id``, so ``pppkit-eval``'s results CSV names BOP's scenes.
    """

    def __init__(
        self,
        root: str | Path,
        split: str | Mapping[str, Sequence[int]] = "train",
        objects: Sequence[str | int] | None = None,
        *,
        train_split: str = "train",
        test_split: str = "test",
        targets_file: str | None = BOP_TARGETS,
        val_fraction: float = 0.1,
        etas: float | Mapping[str, float] | None = None,
        **kwargs: Any,
    ) -> None:
        root = Path(root)
        self._test_split = str(test_split)
        self._keep_objects = None if objects is None else {str(o) for o in objects}
        self._infos = load_models_info(Path(kwargs.get("models_root") or root / "models") / "models_info.json")
        path = None if targets_file is None else root / targets_file
        self._targets = (
            {(t["scene_id"], t["im_id"], t["obj_id"]) for t in load_bop_targets(path)}
            if path is not None and path.is_file()
            else None
        )
        kwargs.setdefault("train", split == "train")
        if isinstance(split, str):
            if split not in ("train", "val", "test"):
                raise ValueError(
                    f"split must be 'train', 'val', 'test' or a mapping scene folder -> ids, got {split!r}"
                )
            split = with_validation(bop_split(root, train_split, test_split, targets_file), val_fraction)[split]
        if isinstance(etas, (int, float)):  # one index for every object
            etas = {self._object_name("", i, info): float(etas) for i, info in self._infos.items()}
        super().__init__(root, split, None, scene_gt_unit="mm", etas=etas, **kwargs)

    def _keeps(self, name: str, im_id: int, obj_id: int) -> bool:
        if self._keep_objects is not None:
            names = {str(obj_id), self._object_name(name, obj_id, self._infos.get(obj_id, {}))}
            if not names & self._keep_objects:
                return False
        in_test = name.split("/")[0] == self._test_split
        return not in_test or self._targets is None or (self._scene_of(name, obj_id), im_id, obj_id) in self._targets

    def _object_name(self, name: str, obj_id: int, info: Mapping[str, Any]) -> str:
        return str(info.get("name", f"obj_{obj_id:06d}"))

    def _scene_of(self, name: str, obj_id: int) -> int:
        scene = Path(name).name
        if not scene.isdigit():
            raise ValueError(f"{self.root / name}: a BOP scene folder is named by its scene id (000001), got {scene!r}")
        return int(scene)
