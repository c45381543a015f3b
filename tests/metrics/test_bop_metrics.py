"""MSSD / MSPD (BOP definitions) and average recall on hand-computed cube and cylinder cases."""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from pppkit.geometry import pad_symmetries, symmetry_transforms
from pppkit.metrics import MSPD_THRESHOLDS, MSSD_THRESHOLDS, average_recall, bop, mspd, mssd

D = torch.float64
A = 0.05
CUBE = torch.tensor([[sx, sy, sz] for sx in (-A, A) for sy in (-A, A) for sz in (-A, A)], dtype=D)[None]
I = torch.eye(3, dtype=D)[None]
T = torch.tensor([[0.0, 0.0, 1.0]], dtype=D)
K = torch.tensor([[[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]]], dtype=D)
CYL_INFO = {"symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}


def _rz(theta):
    c, s = math.cos(theta), math.sin(theta)
    return torch.tensor([[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]], dtype=D)


def _cylinder(n=90, r=0.03):
    a = torch.arange(n, dtype=D) * 2 * math.pi / n
    ring = torch.stack([r * a.cos(), r * a.sin(), torch.zeros(n, dtype=D)], -1)
    return torch.cat([ring + torch.tensor([0, 0, 0.04], dtype=D), ring - torch.tensor([0, 0, 0.04], dtype=D)])[None]


def _loop_reference(R_e, t_e, R_g, t_g, pts, sym_R, sym_t, K=None):
    """BOP's definition: a loop over symmetries, max over points, min over symmetries."""

    def proj(X):
        uvw = X @ K[0].T
        return uvw[:, :2] / uvw[:, 2:]

    est = pts[0] @ R_e[0].T + t_e[0]
    errs = []
    for S, s in zip(sym_R[0], sym_t[0]):
        gt = pts[0] @ (R_g[0] @ S).T + (R_g[0] @ s + t_g[0])
        d = (proj(est) - proj(gt)) if K is not None else (est - gt)
        errs.append(d.norm(dim=-1).max())
    return min(errs)


def test_mssd_cube_hand_cases():
    R = _rz(math.pi / 2)
    # Without symmetries the farthest corner moves by 2a; with the 4-fold symmetry about z: 0.
    assert torch.isclose(mssd(R, T, I, T, CUBE), torch.tensor([2 * A], dtype=D))
    sym = torch.cat([_rz(k * math.pi / 2) for k in range(4)])[None]
    assert mssd(R, T, I, T, CUBE, sym) < 1e-12
    d = torch.tensor([[0.0, 0.0, 0.02]], dtype=D)
    assert torch.isclose(mssd(I, T + d, I, T, CUBE, sym), torch.tensor([0.02], dtype=D))


def test_mspd_cube_hand_case():
    dx = torch.tensor([[0.01, 0.0, 0.0]], dtype=D)
    # Shift 1 cm in x: 600·0.01/z px, largest for the nearest corners (z = 1 − a).
    assert torch.isclose(mspd(I, T + dx, I, T, CUBE, None, None, K), torch.tensor([6.0 / (1 - A)], dtype=D))


def test_cylinder_rotation_about_axis():
    pts = _cylinder()
    R_s, t_s = symmetry_transforms(CYL_INFO, dtype=D)
    sym_R, sym_t = R_s[None], t_s[None]
    step = 2 * math.pi / 315
    R_on = _rz(37 * step)  # on the BOP grid: an exact member of the set
    assert mssd(R_on, T, I, T, pts, sym_R, sym_t) < 1e-12
    assert mspd(R_on, T, I, T, pts, sym_R, sym_t, K) < 1e-9
    assert mssd(R_on, T, I, T, pts) > 0.01  # no symmetries: large
    R_off = _rz(37.5 * step)  # half-way between grid rotations: at most the chord of half a step
    assert mssd(R_off, T, I, T, pts, sym_R, sym_t) <= 0.03 * 2 * math.sin(step / 4) + 1e-12


def test_against_loop_reference_and_chunking(monkeypatch):
    g = torch.Generator().manual_seed(0)
    info = {"symmetries_discrete": [[1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 10.0, 0, 0, 0, 1]], **CYL_INFO}
    R_s, t_s = symmetry_transforms(info, 0.2, dtype=D)
    pts = torch.randn(1, 60, 3, generator=g, dtype=D) * 0.03
    R_e = torch.from_numpy(Rotation.random(1, random_state=4).as_matrix())
    R_g = torch.from_numpy(Rotation.random(1, random_state=5).as_matrix())
    t_e = T + torch.randn(1, 3, generator=g, dtype=D) * 0.01
    args = (R_e, t_e, R_g, T, pts, R_s[None], t_s[None])
    ref_s = _loop_reference(*args)
    ref_p = _loop_reference(*args, K=K)
    whole_s, whole_p = mssd(*args), mspd(*args, K)
    assert torch.isclose(whole_s, ref_s, rtol=1e-12) and torch.isclose(whole_p, ref_p, rtol=1e-12)
    monkeypatch.setattr(bop, "_CHUNK_ELEMENTS", 100)  # many chunks over the symmetries and points
    chunked_s, chunked_p = mssd(*args), mspd(*args, K)
    assert torch.isclose(chunked_s, ref_s, rtol=1e-12) and torch.isclose(chunked_p, ref_p, rtol=1e-12)
    assert torch.isclose(chunked_s, whole_s, rtol=1e-12) and torch.isclose(chunked_p, whole_p, rtol=1e-12)


def test_padded_batch_equals_individual():
    pts = _cylinder().expand(2, -1, -1)
    sym_R, sym_t = pad_symmetries([symmetry_transforms({}, dtype=D), symmetry_transforms(CYL_INFO, 0.5, dtype=D)])
    R = torch.cat([_rz(0.3), _rz(0.3)])
    out = mssd(R, T.expand(2, 3), I.expand(2, 3, 3), T.expand(2, 3), pts, sym_R, sym_t)
    assert torch.isclose(out[0], mssd(_rz(0.3), T, I, T, pts[:1]))
    single = symmetry_transforms(CYL_INFO, 0.5, dtype=D)
    assert torch.isclose(out[1], mssd(_rz(0.3), T, I, T, pts[:1], single[0][None], single[1][None]))


def test_average_recall_and_thresholds():
    assert MSSD_THRESHOLDS[0] == 0.05 and MSSD_THRESHOLDS[-1] == 0.5 and len(MSSD_THRESHOLDS) == 10
    assert MSPD_THRESHOLDS == tuple(float(5 * i) for i in range(1, 11))
    err = torch.tensor([0.012, 0.3, 0.0])
    th = torch.tensor([0.1 * k for k in MSSD_THRESHOLDS]).expand(3, -1)  # diameter 0.1
    # 0.012 < 0.1·k for k = 0.15 .. 0.5 (8 of 10); 0.3: none; 0.0 but failed: none.
    assert average_recall(err, th, torch.tensor([True, True, False])) == pytest.approx(8 / 30)
    with pytest.raises(ValueError, match="thresholds"):
        average_recall(err, torch.ones(2, 10))


@pytest.mark.parametrize("subset", [64, 2])  # 2 points: loose bounds, so the exact fallback runs
def test_mspd_pruning_is_exact_for_large_symmetry_sets(subset, monkeypatch):
    # P > 64 and M = 630 > 16: the pruned path; poses from near-correct to far off.
    monkeypatch.setattr(bop, "_MSPD_SUBSET", subset)
    g = torch.Generator().manual_seed(2)
    info = {"symmetries_discrete": [[1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]], **CYL_INFO}
    R_s, t_s = symmetry_transforms(info, dtype=D)
    pts = torch.randn(1, 200, 3, generator=g, dtype=D) * torch.tensor([0.03, 0.03, 0.06], dtype=D)
    R_g = torch.from_numpy(Rotation.random(1, random_state=7).as_matrix())
    for noise in (0.01, 0.3, 2.0):
        R_e = torch.from_numpy(
            (
                Rotation.from_rotvec(np.array([0.3, -0.5, 0.8]) * noise) * Rotation.from_matrix(R_g[0].numpy())
            ).as_matrix()
        )[None]
        t_e = T + torch.randn(1, 3, generator=g, dtype=D) * 0.01
        args = (R_e, t_e, R_g, T, pts, R_s[None], t_s[None])
        ref = _loop_reference(*args, K=K)
        assert torch.isclose(mspd(*args, K), ref, rtol=1e-12), noise
        capped = mspd(*args, K, max_error=20.0)
        assert (capped > 20.0) if ref > 20.0 else torch.isclose(capped, ref, rtol=1e-12)
