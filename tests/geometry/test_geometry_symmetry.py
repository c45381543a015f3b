"""symmetry_transforms / pad_symmetries: counts and contents against an independent BOP-style loop."""

import math

import numpy as np
import pytest
import torch

from pppkit.geometry import pad_symmetries, symmetry_transforms

FLIP_X = [1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 20.0, 0, 0, 0, 1]  # 180° about x, then 20 mm along z
ROT_Z90 = [0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]


def _rodrigues(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def _reference(info, step):
    """The BOP toolkit's procedure written out as loops (mm in, mm out), identity included."""
    disc = [(np.eye(3), np.zeros(3))]
    for s in info.get("symmetries_discrete", []):
        m = np.reshape(s, (4, 4))
        disc.append((m[:3, :3], m[:3, 3]))
    cont = []
    for s in info.get("symmetries_continuous", []):
        n = int(np.ceil(np.pi / step))
        for i in range(n):
            R = _rodrigues(s["axis"], i * 2 * np.pi / n)
            o = np.asarray(s["offset"], float)
            cont.append((R, -R @ o + o))
    if not cont:
        return disc
    return [(Rc @ Rd, Rc @ td + tc) for Rd, td in disc for Rc, tc in cont]


def _compare(info, step=0.01):
    R, t = symmetry_transforms(info, step, dtype=torch.float64)
    ref = _reference(info, step)
    assert R.shape == (len(ref), 3, 3) and t.shape == (len(ref), 3)
    np.testing.assert_allclose(R.numpy(), np.stack([r for r, _ in ref]), atol=1e-12)
    np.testing.assert_allclose(t.numpy(), np.stack([v for _, v in ref]) * 1e-3, atol=1e-14)
    return R, t


def test_no_symmetry_is_identity_only():
    R, t = symmetry_transforms({"diameter": 100.0})
    assert torch.equal(R, torch.eye(3)[None]) and torch.equal(t, torch.zeros(1, 3))


def test_discrete_only_counts_and_contents():
    R, t = _compare({"symmetries_discrete": [FLIP_X, ROT_Z90]})
    assert R.shape[0] == 3
    assert torch.allclose(t[1], torch.tensor([0.0, 0.0, 0.02], dtype=torch.float64))  # mm -> m


@pytest.mark.parametrize("step, count", [(0.01, 315), (0.1, 32), (0.5, 7), (math.pi, 1)])
def test_continuous_only_counts(step, count):
    info = {"symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}
    R, _ = _compare(info, step)
    assert R.shape[0] == count
    # Rotations by i * 2π/n about z, identity first.
    angles = torch.atan2(R[:, 1, 0], R[:, 0, 0]) % (2 * math.pi)
    expect = torch.arange(count, dtype=torch.float64) * 2 * math.pi / count
    assert torch.allclose(angles, expect, atol=1e-12)
    assert torch.allclose(R[:, 2], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(count, 3))


def test_continuous_offset_fixes_the_axis():
    info = {"symmetries_continuous": [{"axis": [1, 1, 0], "offset": [10.0, -10.0, 5.0]}]}
    R, t = _compare(info, 0.05)
    on_axis = torch.tensor([0.010, -0.010, 0.005], dtype=torch.float64) + 0.3 * torch.tensor(
        [1.0, 1.0, 0.0], dtype=torch.float64
    )
    assert torch.allclose(R @ on_axis + t, on_axis.expand_as(t), atol=1e-12)


def test_discrete_and_continuous_combined():
    info = {"symmetries_discrete": [FLIP_X], "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}
    R, t = _compare(info)
    assert R.shape[0] == 2 * 315
    # Second block: continuous rotations after the flip, translated by R_c t_d + t_c = (0, 0, 20 mm).
    assert torch.allclose(t[315:], torch.tensor([0.0, 0.0, 0.02], dtype=torch.float64).expand(315, 3))


def test_two_continuous_axes_concatenate():
    info = {
        "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}, {"axis": [1, 0, 0], "offset": [0, 0, 0]}]
    }
    R, _ = _compare(info, 0.1)
    assert R.shape[0] == 64


def test_every_transform_maps_a_cylinder_onto_itself():
    # Cylinder about z, centred at z = 10 mm: continuous z symmetry plus a flip about the x axis through its centre.
    a = torch.linspace(0, 2 * math.pi, 64, dtype=torch.float64)
    rim = torch.stack([0.03 * a.cos(), 0.03 * a.sin(), torch.zeros_like(a)], -1)
    pts = torch.cat(
        [
            rim + torch.tensor([0.0, 0.0, 0.03], dtype=torch.float64),
            rim + torch.tensor([0.0, 0.0, -0.01], dtype=torch.float64),
        ]
    )
    info = {"symmetries_discrete": [FLIP_X], "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 10]}]}
    R, t = symmetry_transforms(info, dtype=torch.float64)
    moved = pts @ R.transpose(1, 2) + t[:, None]  # (M, P, 3)
    radius = moved[..., :2].norm(dim=-1)
    assert torch.allclose(radius, torch.full_like(radius, 0.03))
    z = moved[..., 2]
    assert torch.allclose(torch.minimum((z - 0.03).abs(), (z + 0.01).abs()), torch.zeros_like(z), atol=1e-12)


def test_unit_key_and_argument():
    info_m = {"symmetries_discrete": [[*FLIP_X[:11], 0.02, *FLIP_X[12:]]], "unit": "m"}
    _, t_m = symmetry_transforms(info_m)
    _, t_mm = symmetry_transforms({"symmetries_discrete": [FLIP_X]})
    assert torch.allclose(t_m, t_mm)
    _, t_forced = symmetry_transforms({"symmetries_discrete": [FLIP_X]}, unit="m")
    assert torch.isclose(t_forced[1, 2], torch.tensor(20.0))


def test_dtype_device():
    R, t = symmetry_transforms({}, dtype=torch.float16)
    assert R.dtype == t.dtype == torch.float16


@pytest.mark.parametrize(
    "info, match",
    [
        ({"symmetries_discrete": [[1, 0, 0]]}, "symmetries_discrete\\[0\\]"),
        ({"symmetries_continuous": [{"axis": [0, 0, 1]}]}, "offset"),
        ({"symmetries_continuous": [{"axis": [0, 0, 0], "offset": [0, 0, 0]}]}, "zero vector"),
        ({"symmetries_continuous": [{"axis": [0, 1], "offset": [0, 0, 0]}]}, "axis"),
    ],
)
def test_bad_entries(info, match):
    with pytest.raises(ValueError, match=match):
        symmetry_transforms(info)


def test_bad_step_and_unit():
    with pytest.raises(ValueError, match="max_step"):
        symmetry_transforms({}, 0.0)
    with pytest.raises(ValueError, match="unit"):
        symmetry_transforms({}, unit="cm")


def test_pad_symmetries():
    a = symmetry_transforms({})
    b = symmetry_transforms({"symmetries_discrete": [FLIP_X, ROT_Z90]})
    R, t = pad_symmetries([a, b], num=4)
    assert R.shape == (2, 4, 3, 3) and t.shape == (2, 4, 3)
    assert torch.equal(R[0], torch.eye(3).expand(4, 3, 3)) and torch.equal(t[0], torch.zeros(4, 3))
    assert torch.equal(R[1, :3], b[0]) and torch.equal(R[1, 3], torch.eye(3))
    with pytest.raises(ValueError, match="num=2"):
        pad_symmetries([a, b], num=2)
    with pytest.raises(ValueError, match="empty"):
        pad_symmetries([])
    with pytest.raises(ValueError, match="transforms\\[0\\]"):
        pad_symmetries([(torch.eye(3), torch.zeros(3))])
