"""Pins of the simulator and the datasets that hold on any x86-64 CPU.

What the renderer draws is pinned by small stored reference arrays (``pinned_reference.npz``
beside this file), compared with the tolerances of ``docs/simulator.md`` (Reproducibility):
integer and bool fields exactly, float fields within ``RTOL``/``ATOL``, quantised images
(``bits`` > 0) within one level at no more than ``MAX_LEVEL_FLIPS`` of their values. Last-bit
digests of float output are not used: torch's transcendental functions (through Intel MKL's
vector math, which picks its code path by CPU vendor and ISA) and OpenBLAS's kernels change the
last bit between CPUs. On the same machine the renders are byte-identical (``test_same_process_byte_identical``).

Each field is pinned by ``SAMPLES`` values at fixed positions plus its sum and sum of absolute
values over the whole array, so a behaviour change anywhere in the field moves it. A change that
alters what is rendered or sampled must raise ``RENDERER_VERSION`` and rewrite the reference on
purpose: ``PYTHONPATH=. python tests/sim/test_pinned_digests.py --write``.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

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

REFERENCE = Path(__file__).with_name("pinned_reference.npz")
CAMERA = DEFAULT_CAMERA.scaled(0.15)  # 92 x 77: every branch of the renderer, fast
MOSAIC_CAMERA = DEFAULT_CAMERA.scaled(0.125)  # 76 x 64: the mosaic needs multiples of 4

#: Tolerances across CPUs (stated in docs/simulator.md). Float fields: |a - b| <= ATOL + RTOL |b|;
#: the largest cross-CPU difference seen is about 2e-7 (relative, Zen 4 vs Ice Lake).
RTOL, ATOL = 1e-5, 1e-6
#: Quantised images: one level at most, at no more than this fraction of their values.
MAX_LEVEL_FLIPS = 1e-3
SAMPLES = 64

FRAME_FIELDS = (
    "quad", "depth", "mask", "mask_visib", "normals", "nocs", "R", "t", "K", "bbox_obj", "bbox_visib", "raw"
)  # fmt: skip
QUANTISED = ("quad", "raw")  # fields that hold sensor levels when ``bits`` > 0
PINNED_FRAMES = [(name, seed) for name in OBJECT_NAMES for seed in (0, 1)]


def _frame_arrays(frame) -> dict[str, np.ndarray]:
    out = {k: np.asarray(getattr(frame, k)) for k in FRAME_FIELDS if getattr(frame, k) is not None}
    out["scalars"] = np.array(
        [frame.obj_id, frame.eta, frame.px_count_all, frame.px_count_visib, frame.visib_fract, frame.bits]
    )
    out |= {f"components/{k}": np.asarray(v) for k, v in frame.components.items()}
    return out


def _level(frame, key: str) -> float:
    """The sensor's level in the field's units (0 where the field is not quantised)."""
    return 1.0 / (2**frame.bits - 1) if frame.bits and key in QUANTISED else 0.0


def _noisy_frame(name: str, seed: int):
    return render_frame(name, seed=(seed, 7), camera=CAMERA, config=SceneConfig(noise=True))


def _variant_frames() -> dict[str, object]:
    upright = SceneConfig(rotation="upright", bits=16, mosaic="rgb", num_clutter=(2, 3))
    return {
        # upright views, 16 bits, mosaic, noise-free components: the branches the defaults skip
        "upright16_mosaic_components": render_frame(
            "bottle", seed=3, camera=MOSAIC_CAMERA, config=upright, return_components=True
        ),
        "float_no_noise_clutter": render_frame(
            "knife",
            seed=5,
            camera=CAMERA,
            config=SceneConfig(bits=0, noise=False, num_clutter=(3, 3), occluder_prob=0.9),
            pose=(np.eye(3), np.array([0.01, -0.02, 0.3])),
        ),
    }


def _as_tensor_free(sample: Mapping) -> dict[str, np.ndarray]:
    return {k: v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v) for k, v in sample.items()}


def _simulated_samples() -> dict[str, dict[str, np.ndarray]]:
    # nearest targets, as the reference was written; coverage targets have analytic tests (tests/geometry, tests/data)
    out = {}
    for index, train in ((0, False), (3, True)):
        ds = SimulatedPolarDataset(
            ["teapot", "fork"], length=4, seed=11, camera=CAMERA, in_size=32, out_size=8, train=train, targets="nearest"
        )
        out[f"simulated/{index}/{train}"] = _as_tensor_free(ds[index])
    return out


def _disk_dataset(root: Path) -> tuple[dict[str, object], dict[str, dict[str, np.ndarray]]]:
    """(the JSON files of a written dataset by relative path, its samples by key)."""
    write_dataset(root, ["cup", "bottle"], num_frames=3, seed=5, camera=CAMERA, train_fraction=0.4, progress=False)
    files = {str(p.relative_to(root)): p for p in sorted(root.rglob("*")) if p.is_file()}
    jsons = {k: json.loads(p.read_text()) for k, p in files.items() if k.endswith(".json") and "/.frames/" not in k}
    samples = {}
    for split in ("train", "test"):
        ds = PolarPoseDataset(root, split, in_size=32, out_size=8, seed=2, num_points=50, targets="nearest")
        for index in (0, 1):
            samples[f"disk/{split}/{index}"] = _as_tensor_free(ds[index])
    return {"paths": sorted(files), "json": jsons}, samples


def _positions(size: int) -> np.ndarray:
    """Fixed sample positions of an array of ``size`` values (numpy's PCG64 is the same on every platform)."""
    n = min(size, SAMPLES)
    return np.sort(np.random.default_rng(size).choice(size, n, replace=False))


def _summary(a: np.ndarray) -> dict[str, np.ndarray]:
    flat = a.reshape(-1)
    f64 = flat.astype(np.float64)
    return {"samples": flat[_positions(flat.size)], "sums": np.array([f64.sum(), np.abs(f64).sum()])}


def _case_arrays() -> dict[str, tuple[dict[str, np.ndarray], Callable[[str], float]]]:
    """Every pinned case: ``{case: (arrays, level of a field)}`` (frames, variants, simulated samples)."""
    cases = {}
    for name, seed in PINNED_FRAMES:
        frame = _noisy_frame(name, seed)
        cases[f"frame/{name}/{seed}"] = (_frame_arrays(frame), lambda k, f=frame: _level(f, k))
    for key, frame in _variant_frames().items():
        cases[f"variant/{key}"] = (_frame_arrays(frame), lambda k, f=frame: _level(f, k))
    # samples are float images read or rendered at 8 bits and resampled: not on the level grid
    cases |= {k: (v, lambda _k: 0.0) for k, v in _simulated_samples().items()}
    return cases


def _pack(cases: Mapping[str, Mapping[str, np.ndarray]]) -> tuple[dict[str, list], np.ndarray]:
    """``({"case|field": [offset, dtype, shape]}, float64 values)``: each field's samples, then its two sums."""
    index, values, offset = {}, [], 0
    for case, arrays in cases.items():
        for field, a in arrays.items():
            summary = _summary(a)
            v = np.concatenate([summary["samples"].astype(np.float64), summary["sums"]])
            index[f"{case}|{field}"] = [offset, a.dtype.str, list(a.shape)]
            values.append(v)
            offset += v.size
    return index, np.concatenate(values)


class Reference:
    """The stored reference: per ``case|field`` its dtype, shape, samples and sums."""

    def __init__(self, path: Path = REFERENCE):
        with np.load(path) as data:
            self.index = json.loads(str(data["index"]))
            self.values = data["values"]
            self.disk = json.loads(str(data["disk"]))

    def fields(self, case: str) -> list[str]:
        return sorted(k.split("|", 1)[1] for k in self.index if k.split("|", 1)[0] == case)

    def get(self, case: str, field: str) -> tuple[str, tuple[int, ...], dict[str, np.ndarray]]:
        offset, dtype, shape = self.index[f"{case}|{field}"]
        n = min(int(np.prod(shape)), SAMPLES)
        v = self.values[offset : offset + n + 2]
        return dtype, tuple(shape), {"samples": v[:n], "sums": v[n:]}


def compare(case: str, arrays: Mapping[str, np.ndarray], level: Callable[[str], float], ref: Reference) -> list[str]:
    """The fields of ``case`` that are outside the stated tolerances of the reference ``ref`` (empty: all within)."""
    stored = ref.fields(case)
    bad = [f"{f}: missing" for f in stored if f not in arrays] + [f"{f}: not pinned" for f in arrays if f not in stored]
    for field in sorted(set(stored) & set(arrays)):
        a = arrays[field]
        dtype, shape, want = ref.get(case, field)
        if a.dtype.str != dtype or tuple(a.shape) != shape:
            bad.append(f"{field}: {a.dtype.str}{a.shape} != {dtype}{shape}")
            continue
        got = {k: v.astype(np.float64) for k, v in _summary(a).items()}
        if a.dtype.kind not in "fc":
            ok = all(np.array_equal(got[k], want[k]) for k in got)
        elif step := level(field):  # quantised: one level at a few values, so the sums move by at most that much
            slack = MAX_LEVEL_FLIPS * a.size * step + ATOL
            d = np.abs(got["samples"] - want["samples"])
            ok = d.max(initial=0.0) <= step * (1 + 1e-3) and bool(np.all(np.abs(got["sums"] - want["sums"]) <= slack))
        else:
            ok = np.allclose(got["samples"], want["samples"], rtol=RTOL, atol=ATOL, equal_nan=True) and np.allclose(
                got["sums"], want["sums"], rtol=RTOL, atol=ATOL * a.size
            )
        if not ok:
            bad.append(f"{field}: outside the tolerance")
    return bad


@pytest.fixture(scope="module")
def reference():
    return Reference()


def test_every_zoo_object_is_pinned(reference):
    cases = {k.split("|")[0] for k in reference.index}
    assert {f"frame/{n}/{s}" for n in OBJECT_NAMES for s in (0, 1)} <= cases


@pytest.mark.parametrize("name, seed", PINNED_FRAMES)
def test_frame(name, seed, reference):
    frame = _noisy_frame(name, seed)
    assert compare(f"frame/{name}/{seed}", _frame_arrays(frame), lambda k: _level(frame, k), reference) == []


def test_frame_variants(reference):
    for key, frame in _variant_frames().items():
        assert compare(f"variant/{key}", _frame_arrays(frame), lambda k, f=frame: _level(f, k), reference) == [], key


def test_simulated_dataset(reference):
    for case, arrays in _simulated_samples().items():
        assert compare(case, arrays, lambda _k: 0.0, reference) == [], case


def _close(a: object, b: object, path: str = "") -> list[str]:
    """Paths where two JSON values differ beyond RTOL/ATOL (numbers) or at all (the rest)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [path or "."]
        return [p for k in sorted(a) for p in _close(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [path]
        return [p for i, (x, y) in enumerate(zip(a, b, strict=True)) for p in _close(x, y, f"{path}[{i}]")]
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        return [] if abs(a - b) <= ATOL + RTOL * abs(b) else [path]
    return [] if a == b else [path]


def test_written_dataset_and_samples(tmp_path, reference):
    files, samples = _disk_dataset(tmp_path)
    stored = reference.disk
    assert files["paths"] == stored["paths"]
    assert _close(files["json"], stored["json"]) == []
    for case, arrays in samples.items():
        assert compare(case, arrays, lambda _k: 0.0, reference) == [], case


def test_same_process_byte_identical():
    """Same machine, same inputs: byte-identical renders (the stronger guarantee there)."""
    a, b = (_variant_frames()["upright16_mosaic_components"] for _ in range(2))
    for key, value in _frame_arrays(a).items():
        assert _frame_arrays(b)[key].tobytes() == value.tobytes(), key


def write_reference(path: Path = REFERENCE) -> None:
    """Render every pinned case and store its reference (run on purpose after a RENDERER_VERSION change)."""
    import tempfile

    cases = {k: arrays for k, (arrays, _) in _case_arrays().items()}
    with tempfile.TemporaryDirectory() as tmp:
        files, samples = _disk_dataset(Path(tmp))
    cases |= samples
    index, values = _pack(cases)
    np.savez_compressed(path, index=np.array(json.dumps(index)), values=values, disk=np.array(json.dumps(files)))


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: PYTHONPATH=. python tests/sim/test_pinned_digests.py --write")
    write_reference()
    print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes)")
