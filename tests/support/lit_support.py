"""Support for the Lightning-layer tests: config composition and a tiny analytic box dataset.

The box data (exact NOCS / mask / normals, polarisation from pppkit's forward model) is independent
of the ray-cast simulator, so the training-mechanics tests (resume, DDP, fast_dev_run) are fast and
deterministic; every sample is a pure function of ``(seed, index)``. This module is importable by
name (conftest puts this folder on ``sys.path``) so that ``ddp_spawn`` children can unpickle it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader, Dataset

from pppkit.geometry import coordinate_map, egocentric_to_allocentric, render_box_nocs, roi_intrinsics, site_encode
from pppkit.polar import render_polarisation, view_directions

#: Overrides that make any train config tiny and CPU-only (ROI 64 -> 16, ResNet-18, width 32).
TINY = [
    "model/size=tiny",
    "trainer.accelerator=cpu",
    "trainer.devices=1",
    "trainer.strategy=auto",
    "trainer.precision=32-true",
    "trainer.enable_progress_bar=false",
    "trainer.benchmark=false",
    "logger=none",
    "data.num_workers=0",
    "data.batch_size=4",
    "eval.overlays=2",
    "eval.sheet=2",
]


def can_data(name: str, *, frames: int = 8, scale: float = 0.2, points: int = 200) -> list[str]:
    """Data overrides of a small rendered can dataset (half its frames train), read in the main process."""
    return [
        f"data.name={name}",
        "data.objects=[can]",
        f"data.camera={{scale:{scale}}}",
        f"data.render.num_frames={frames}",
        "data.render.train_fraction=0.5",
        "data.render.workers=0",
        "data.render.write_depth=false",
        "data.batch_size=2",
        "data.num_workers=0",
        f"data.num_points={points}",
    ]


def compose(config: str, overrides: list[str]):
    """Compose ``pppkit/conf/<config>.yaml`` with overrides (what ``hydra.main`` would build)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    with initialize_config_module("pppkit.conf", version_base="1.3"):
        return hydra_compose(config, overrides=overrides)


EXTENTS = (0.10, 0.07, 0.05)
IMAGE = (240, 320)  # H, W
K_FULL = ((300.0, 0.0, 159.5), (0.0, 300.0, 119.5), (0.0, 0.0, 1.0))


def _random_rotation(g: torch.Generator) -> torch.Tensor:
    q = torch.randn(4, generator=g, dtype=torch.float64)
    w, x, y, z = (q / q.norm()).tolist()
    return torch.tensor(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ],
        dtype=torch.float32,
    )


def _box_normals(nocs: torch.Tensor, mask: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
    """Camera-frame face normals from box NOCS: the face is the coordinate closest to 0 or 1."""
    dist = torch.minimum(nocs, 1 - nocs)  # (3, s, s)
    axis = dist.argmin(0)
    sign = torch.where(torch.gather(nocs, 0, axis[None])[0] > 0.5, 1.0, -1.0)
    n_model = torch.nn.functional.one_hot(axis, 3).permute(2, 0, 1).float() * sign
    n_cam = torch.einsum("ij,jhw->ihw", R, n_model)
    return n_cam * mask


class BoxROIDataset(Dataset):
    """ROI samples of one box object (obj_id 1) with the batch keys of docs/architecture.md."""

    def __init__(
        self, num: int, in_size: int = 64, out_size: int = 16, seed: int = 0, obj_id: int = 1, scene_id: int = 0
    ) -> None:
        self.num, self.in_size, self.out_size, self.seed = num, in_size, out_size, seed
        self.obj_id, self.scene_id = obj_id, scene_id
        g = torch.Generator().manual_seed(1234)
        self.points = (torch.rand(64, 3, generator=g) - 0.5) * torch.tensor(EXTENTS)

    def __len__(self) -> int:
        return self.num

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        g = torch.Generator().manual_seed(self.seed * 100003 + index)
        R = _random_rotation(g)
        t = torch.tensor([0.0, 0.0, 0.5]) + (torch.rand(3, generator=g) - 0.5) * torch.tensor([0.12, 0.08, 0.2])
        K = torch.tensor(K_FULL)
        extents = torch.tensor(EXTENTS)
        uvw = K @ t
        center = (uvw[:2] / uvw[2])[None]
        size = torch.tensor([1.5 * 300.0 * float(extents.norm()) / float(t[2])])
        nocs_in, mask_in = render_box_nocs(R[None], t[None], extents[None], K[None], center, size, self.in_size)
        nocs, mask = render_box_nocs(R[None], t[None], extents[None], K[None], center, size, self.out_size)
        K_roi = roi_intrinsics(K[None], center, size, self.in_size)
        normals_in = _box_normals(nocs_in[0], mask_in[0], R)
        rays = view_directions(K_roi, self.in_size, self.in_size)
        shade = (0.2 + 0.8 * (-normals_in * rays[0]).sum(0, keepdim=True).clamp_min(0)) * mask_in[0] + 0.05
        colour = torch.tensor([0.7, 0.5, 0.3]).view(3, 1, 1) * shade
        n_safe = torch.where(mask_in[0] > 0, normals_in, -rays[0])
        quad = render_polarisation(n_safe[None], rays, 1.5, colour[None], 0.2 * colour[None] * mask_in)[0]
        return {
            "quad": quad.float(),
            "eta": torch.tensor(1.5),
            "K": K,
            "K_roi": K_roi[0],
            "roi_center": center[0],
            "roi_size": size[0],
            "coords2d": coordinate_map(center, size, self.out_size, IMAGE)[0],
            "mask": mask[0],
            "nocs": nocs[0],
            "normals": _box_normals(nocs[0], mask[0], R),
            "R": R,
            "t": t,
            "R_allo": egocentric_to_allocentric(R[None], t[None])[0],
            "site": site_encode(t[None], K[None], center, size, self.out_size)[0],
            "points": self.points,
            "extents": extents,
            "diameter": extents.norm(),
            "sym_R": torch.eye(3)[None],
            "sym_t": torch.zeros(1, 3),
            "symmetric": torch.tensor(False),
            "obj_id": torch.tensor(self.obj_id),
            "scene_id": torch.tensor(self.scene_id),
            "im_id": torch.tensor(index),
        }


class BoxDataModule(L.LightningDataModule):
    """Train / val / test loaders over :class:`BoxROIDataset` (disjoint seeds per split)."""

    def __init__(
        self, train: int = 8, val: int = 4, test: int = 4, in_size: int = 64, out_size: int = 16, batch_size: int = 4
    ) -> None:
        super().__init__()
        self.sizes = {"train": train, "val": val, "test": test}
        self.in_size, self.out_size, self.batch_size = in_size, out_size, batch_size

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        seed = {"train": 0, "val": 1, "test": 2}[split]
        ds = BoxROIDataset(self.sizes[split], self.in_size, self.out_size, seed=seed)
        return DataLoader(ds, batch_size=self.batch_size, shuffle=shuffle, num_workers=0)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False)

    def object_info(self) -> list[dict]:
        return [
            {
                "obj_id": 1,
                "name": "box",
                "eta": 1.5,
                "extents": list(EXTENTS),
                "diameter": math.dist((0, 0, 0), EXTENTS),
                "symmetric": False,
            }
        ]


class EpochRecorder(L.LightningModule):
    """Linear probe that writes, per rank, ``[epoch, im_id, ROI centre]`` of every training sample to
    ``out_dir/rank<r>.json`` (ddp_spawn children cannot hand their state back to the parent)."""

    def __init__(self, out_dir: str) -> None:
        super().__init__()
        self.out_dir = out_dir
        self.w = torch.nn.Parameter(torch.zeros(1))
        self.seen: list[list] = []

    def training_step(self, batch, _):
        for im_id, center in zip(batch["im_id"].tolist(), batch["roi_center"].tolist()):
            self.seen.append([self.current_epoch, im_id, center])
        return (self.w - batch["quad"].mean()) ** 2

    def on_train_end(self) -> None:
        Path(self.out_dir, f"rank{self.global_rank}.json").write_text(json.dumps(self.seen))

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)
