"""Byte-level pins of the simulator and the datasets: SHA-256 of rendered frames and samples.

A refactoring must keep these digests; a change that alters what is rendered or sampled must
raise ``RENDERER_VERSION`` (rendered bytes) and update the digests here on purpose.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch

from pppkit.data import (
    DEFAULT_CAMERA,
    OBJECT_NAMES,
    PolarPoseDataset,
    SceneConfig,
    SimulatedPolarDataset,
    render_frame,
    write_dataset,
)

CAMERA = DEFAULT_CAMERA.scaled(0.15)  # 92 x 77: every branch of the renderer, fast
MOSAIC_CAMERA = DEFAULT_CAMERA.scaled(0.125)  # 76 x 64: the mosaic needs multiples of 4

FRAME_FIELDS = (
    "quad", "depth", "mask", "mask_visib", "normals", "nocs", "R", "t", "K", "bbox_obj", "bbox_visib"
)  # fmt: skip


def _digest(*arrays: object) -> str:
    h = hashlib.sha256()
    for a in arrays:
        if isinstance(a, torch.Tensor):
            a = a.detach().cpu().numpy()
        a = np.ascontiguousarray(np.asarray(a))
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _frame_digest(frame) -> str:
    scalars = np.array(
        [frame.obj_id, frame.eta, frame.px_count_all, frame.px_count_visib, frame.visib_fract, frame.bits]
    )
    arrays = [getattr(frame, k) for k in FRAME_FIELDS] + [scalars]
    if frame.raw is not None:
        arrays.append(frame.raw)
    arrays += [frame.components[k] for k in sorted(frame.components)]
    return _digest(*arrays)


FRAMES = {
    ("cup", 0): "40857d088562eb4e",
    ("cup", 1): "08244fa3f59e2501",
    ("teapot", 0): "635f2f2793bafdc6",
    ("teapot", 1): "f33da8d6d4bc2862",
    ("can", 0): "80e3ea85a6fcdb69",
    ("can", 1): "b4f953e3383a2167",
    ("fork", 0): "98eb0a613d5ec004",
    ("fork", 1): "d26f5ce5f3bd4cd7",
    ("knife", 0): "901c8e05243fb1df",
    ("knife", 1): "1e4a0a5468a20339",
    ("bottle", 0): "df2e8ca5c29c2023",
    ("bottle", 1): "9a843f35788d2f60",
}


def test_every_zoo_object_is_pinned():
    assert {name for name, _ in FRAMES} == set(OBJECT_NAMES)


@pytest.mark.parametrize("name, seed", sorted(FRAMES))
def test_frame_digest(name, seed):
    frame = render_frame(name, seed=(seed, 7), camera=CAMERA, config=SceneConfig(noise=True))
    assert _frame_digest(frame) == FRAMES[name, seed]


VARIANTS = {
    # upright views, 16 bits, mosaic, noise-free components: the branches the defaults skip
    "upright16_mosaic_components": "a11e1d99ebcf528d",
    "float_no_noise_clutter": "5e1e227a8da39ba4",
}


def variant_digests() -> dict[str, str]:
    upright = SceneConfig(rotation="upright", bits=16, mosaic="rgb", num_clutter=(2, 3))
    got = {
        "upright16_mosaic_components": _frame_digest(
            render_frame("bottle", seed=3, camera=MOSAIC_CAMERA, config=upright, return_components=True)
        ),
        "float_no_noise_clutter": _frame_digest(
            render_frame(
                "knife",
                seed=5,
                camera=CAMERA,
                config=SceneConfig(bits=0, noise=False, num_clutter=(3, 3), occluder_prob=0.9),
                pose=(np.eye(3), np.array([0.01, -0.02, 0.3])),
            )
        ),
    }
    return got


def test_frame_digest_variants():
    assert variant_digests() == VARIANTS


def _sample_digest(sample) -> str:
    return _digest(*(sample[k] for k in sorted(sample)))


# per output-grid target kind (RoiConfig.targets): "nearest" pins the samples as they were before coverage targets
SIMULATED = {
    "nearest": {(0, False): "bf84525045d335b8", (3, True): "f838b79283b5e5fd"},
    "coverage": {(0, False): "f9a320676c45b9db", (3, True): "35d7482d3e5810dd"},
}


def simulated_digests(targets: str) -> dict[tuple[int, bool], str]:
    got = {}
    for index, train in sorted(SIMULATED[targets]):
        ds = SimulatedPolarDataset(
            ["teapot", "fork"], length=4, seed=11, camera=CAMERA, in_size=32, out_size=8, train=train, targets=targets
        )
        got[index, train] = _sample_digest(ds[index])
    return got


@pytest.mark.parametrize("targets", sorted(SIMULATED))
def test_simulated_dataset_digest(targets):
    assert simulated_digests(targets) == SIMULATED[targets]


DISK = {
    "files": "25117748c2b67edc",
    ("train", 0): "7ad206977acbcf28",
    ("train", 1): "4a14c3c257adc646",
    ("test", 0): "3831b208e49b0edf",
    ("test", 1): "1797eb83b4a81939",
}
DISK_COVERAGE = {
    ("train", 0): "31866cbdc8a372e8",
    ("train", 1): "b99f3f10e8d03787",
    ("test", 0): "5348aae87ba7e89b",
    ("test", 1): "d724682023394df6",
}


def disk_digests(tmp_path) -> dict:
    write_dataset(tmp_path, ["cup", "bottle"], num_frames=3, seed=5, camera=CAMERA, train_fraction=0.4, progress=False)
    files = sorted(p for p in tmp_path.rglob("*") if p.is_file())
    h = hashlib.sha256()
    for p in files:
        h.update(str(p.relative_to(tmp_path)).encode())
        h.update(p.read_bytes())
    got = {"files": h.hexdigest()[:16]}
    for targets in ("nearest", "coverage"):
        for split in ("train", "test"):
            ds = PolarPoseDataset(tmp_path, split, in_size=32, out_size=8, seed=2, num_points=50, targets=targets)
            for index in (0, 1):
                got[split, index, targets] = _sample_digest(ds[index])
    return got


def test_written_dataset_and_samples_digest(tmp_path):
    got = disk_digests(tmp_path)
    assert {k: v for k, v in got.items() if len(k) != 3 or k[2] == "nearest"} == {
        k if k == "files" else (*k, "nearest"): v for k, v in DISK.items()
    }
    assert {k[:2]: v for k, v in got.items() if len(k) == 3 and k[2] == "coverage"} == DISK_COVERAGE
