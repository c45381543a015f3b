"""PoseEvaluator: hand-computed aggregation with failures, batching invariance, cross-process reduction, tables."""

import json
import math
import os
import socket

import pytest
import torch

from pppkit.geometry import pad_symmetries, symmetry_transforms
from pppkit.metrics import PoseEstimates, PoseEvaluator, PoseTargets
from pppkit.reporting.report import evaluator_markdown

D = torch.float64
N = 12
CYL = {"symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}


_UPDATE_KEYS = (
    "obj_id",
    "R_pred",
    "t_pred",
    "success",
    "R_gt",
    "t_gt",
    "points",
    "diameter",
    "symmetric",
    "sym_R",
    "sym_t",
    "K",
)


def _update(ev, method, data, sel):
    """``ev.update`` with the rows ``sel`` of the synthetic data, positionally."""
    ev.update(method, *(data[k][sel] for k in _UPDATE_KEYS), time_ms=data["time_ms"][sel])


def _rz(theta):
    c, s = math.cos(theta), math.sin(theta)
    return torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=D)


def _ring(n=63, r=0.05):
    a = torch.arange(n, dtype=D) * 2 * math.pi / n
    return torch.stack([r * a.cos(), r * a.sin(), torch.zeros(n, dtype=D)], -1)


def _data():
    """12 samples: objects 1 and 2 (asymmetric, ADD = |shift|) and 3 (ring, symmetric)."""
    obj = torch.tensor([1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3])
    diameter = torch.full((N,), 0.1, dtype=D)
    # Shifts (m) along x; thresholds are 2, 5, 10 mm.
    shift = torch.tensor([0.001, 0.004, 0.008, 0.02, 0.001, 0.001, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=D)
    success = torch.tensor([1, 1, 1, 1, 1, 1, 1, 0, 1, 1, 1, 0], dtype=torch.bool)
    R_gt = torch.eye(3, dtype=D).expand(N, 3, 3).clone()
    R_pred = R_gt.clone()
    # Ring object: rotations about its axis by grid multiples (2π/63 steps) -> ADD-S = 0, ADD large.
    for i, k in zip(range(8, 12), (0, 7, 20, 3)):
        R_pred[i] = _rz(k * 2 * math.pi / 63)
    R_pred[7] = math.nan  # a failed PnP: NaN, success False
    t_gt = torch.tensor([0.0, 0.0, 0.7], dtype=D).expand(N, 3).clone()
    t_pred = t_gt.clone()
    t_pred[:, 0] += shift
    g = torch.Generator().manual_seed(0)
    pts = torch.randn(N, 63, 3, generator=g, dtype=D) * 0.03
    pts[8:] = _ring()
    symmetric = obj == 3
    sets = [
        symmetry_transforms(CYL, 2 * math.pi / 63 * 0.5, dtype=D) if s else symmetry_transforms({}, dtype=D)
        for s in symmetric
    ]
    sym_R, sym_t = pad_symmetries(sets)
    K = torch.tensor([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]], dtype=D).expand(N, 3, 3)
    time_ms = torch.arange(N, dtype=D)
    return dict(
        obj_id=obj,
        R_pred=R_pred,
        t_pred=t_pred,
        success=success,
        R_gt=R_gt,
        t_gt=t_gt,
        points=pts,
        diameter=diameter,
        symmetric=symmetric,
        sym_R=sym_R,
        sym_t=sym_t,
        K=K,
        time_ms=time_ms,
    )


def _feed(ev, data, method, batch, order=None):
    idx = torch.arange(N) if order is None else order
    for start in range(0, N, batch):
        sel = idx[start : start + batch]
        _update(ev, method, data, sel)


def _normals(ev, data, batch):
    g = torch.Generator().manual_seed(1)
    gt = torch.randn(N, 3, 4, 4, generator=g)
    pred = gt + 0.3 * torch.randn(N, 3, 4, 4, generator=g)
    mask = (torch.rand(N, 1, 4, 4, generator=g) > 0.3).float()
    for start in range(0, N, batch):
        s = slice(start, start + batch)
        ev.update_normals(data["obj_id"][s], pred[s], gt[s], mask[s])


def test_hand_computed_aggregation_with_failures():
    data = _data()
    ev = PoseEvaluator(methods=("patch",), object_names={1: "cup", 2: "can", 3: "ring"})
    _feed(ev, data, "patch", N)
    res = ev.compute()["methods"]["patch"]
    o1, o2, o3 = (res["objects"][i] for i in (1, 2, 3))
    # Object 1: errors 1, 4, 8, 20 mm -> recall 1/4, 2/4, 3/4 at 2, 5, 10 mm.
    assert (o1["add_s@0.02d"], o1["add_s@0.05d"], o1["add_s@0.1d"]) == (0.25, 0.5, 0.75)
    # Object 2: 1, 1, 30 mm and one failure (a miss even though its stored error is NaN).
    assert o2["failures"] == 1 and o2["n"] == 4
    assert (o2["add_s@0.02d"], o2["add_s@0.1d"]) == (0.5, 0.5)
    # Object 3: ADD-S for the symmetric ring -> all successful ones hit; one failure.
    assert o3["add_s@0.1d"] == 0.75 and o3["failures"] == 1
    assert o3["re_mean"] < 1e-6  # symmetry-aware rotation error
    assert o1["te_mean"] == pytest.approx((0.001 + 0.004 + 0.008 + 0.02) / 4)
    assert o1["te_median"] == pytest.approx(0.006)
    assert o1["5deg5cm"] == 1.0 and o2["5deg5cm"] == 0.75
    assert o1["time_ms"] == pytest.approx(1.5)
    assert o3["ar_mssd"] == 0.75  # MSSD = 0 for the three successes
    # Mean over objects, counts summed.
    assert res["mean"]["add_s@0.1d"] == pytest.approx((0.75 + 0.5 + 0.75) / 3)
    assert res["mean"]["n"] == 12 and res["mean"]["failures"] == 2


def test_identical_in_one_batch_or_many():
    data = _data()
    outs = []
    for batch in (N, 5, 1):
        ev = PoseEvaluator(object_names={1: "cup"})
        for method in ("patch", "ransac"):
            _feed(ev, data, method, batch)
        _normals(ev, data, batch)
        outs.append((json.dumps(ev.to_json(), sort_keys=True), evaluator_markdown(ev)))
    assert outs[0] == outs[1] == outs[2]
    # A different order changes only float summation order.
    ev = PoseEvaluator(object_names={1: "cup"})
    for method in ("patch", "ransac"):
        _feed(ev, data, method, 4, order=torch.randperm(N, generator=torch.Generator().manual_seed(3)))
    _normals(ev, data, N)
    a, b = ev.to_json(), json.loads(outs[0][0])
    for name, vals in b["methods"]["patch"]["objects"].items():
        for key, v in vals.items():
            assert a["methods"]["patch"]["objects"][name][key] == pytest.approx(v, nan_ok=True), key


def test_merged_states_equal_single_process():
    data = _data()
    full = PoseEvaluator(methods=("patch",))
    _feed(full, data, "patch", N)
    first, second = PoseEvaluator(methods=("patch",)), PoseEvaluator(methods=("patch",))
    idx = torch.arange(N)
    _feed(first, data, "patch", 4, order=idx[:6].repeat(1))  # samples 0..5
    for start in range(6, N, 3):
        sel = idx[start : start + 3]
        _update(second, "patch", data, sel)
    second.merge_state(first)  # what DDP's "cat" reduction does
    assert json.dumps(second.to_json(), sort_keys=True) == json.dumps(full.to_json(), sort_keys=True)


def test_tables_and_json():
    data = _data()
    ev = PoseEvaluator(object_names={1: "cup", 2: "can", 3: "ring"})
    _feed(ev, data, "patch", N)
    _normals(ev, data, N)
    md = evaluator_markdown(ev)
    assert "| cup | 75.0 | – |" in md  # ransac not fed: a dash
    assert "### patch" in md and "### ransac" in md and "### Normals" in md
    js = ev.to_json()
    json.dumps(js, allow_nan=False)  # NaN mapped to None
    assert js["methods"]["patch"]["objects"]["can"]["obj_id"] == 2
    assert js["methods"]["ransac"] == {"objects": {}, "mean": {}}
    assert js["normals"]["all"]["pixels"] > 0


@pytest.mark.filterwarnings("ignore:The ``compute`` method")
def test_update_normals_invalidates_cached_result():
    ev = PoseEvaluator(methods=("patch",))
    _feed(ev, _data(), "patch", N)
    assert ev.compute()["normals"]["all"]["pixels"] == 0
    n = torch.zeros(1, 3, 2, 2)
    n[:, 2] = -1
    ev.update_normals(torch.tensor([1]), n, n, torch.ones(1, 1, 2, 2))
    assert ev.compute()["normals"]["objects"][1]["pixels"] == 4
    ev.reset()
    assert ev.compute()["methods"]["patch"]["objects"] == {}


def test_bad_inputs():
    data = _data()
    ev = PoseEvaluator()
    with pytest.raises(ValueError, match="method"):
        _feed(ev, data, "dlt", N)
    with pytest.raises(ValueError, match="diameter"):
        ev.update(
            "patch",
            data["obj_id"],
            data["R_pred"],
            data["t_pred"],
            data["success"],
            data["R_gt"],
            data["t_gt"],
            data["points"],
            data["diameter"][:3],
            data["symmetric"],
            None,
            None,
            data["K"],
        )
    with pytest.raises(ValueError, match="methods"):
        PoseEvaluator(methods="patch")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank, world, port, out):
    import torch.distributed as dist

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    dist.init_process_group("gloo", rank=rank, world_size=world)
    data = _data()
    ev = PoseEvaluator()
    mine = torch.arange(N)[rank::world]
    _feed(ev, data, "patch", 2, order=mine)  # rank 1 never sees "ransac" either: empty states must sync too
    if rank == 0:
        _normals(ev, data, N)
    res = json.dumps(ev.to_json(), sort_keys=True)
    if rank == 0:
        with open(out, "w") as f:
            f.write(res)
    dist.destroy_process_group()


@pytest.mark.slow
def test_ddp_reduction_gloo(tmp_path):
    import torch.multiprocessing as mp
    from spawn_entry import run

    out = tmp_path / "ddp.json"
    # spawn, not fork: a forked child inherits the parent's started thread pools (OpenMP, gloo) and can
    # deadlock on their locks; spawned children load this module from its file (spawn_entry.run)
    args = (__file__, "_ddp_worker", 2, _free_port(), str(out))
    mp.start_processes(run, args=args, nprocs=2, join=True, start_method="spawn")
    data = _data()
    ref = PoseEvaluator()
    _feed(ref, data, "patch", N, order=torch.cat([torch.arange(N)[0::2], torch.arange(N)[1::2]]))
    _normals(ref, data, N)
    got, want = json.loads(out.read_text()), ref.to_json()
    for name, vals in want["methods"]["patch"]["objects"].items():
        for key, v in vals.items():
            assert got["methods"]["patch"]["objects"][name][key] == pytest.approx(v, nan_ok=True), key
    assert got["normals"]["all"]["pixels"] == want["normals"]["all"]["pixels"]


def test_object_names_with_string_keys():
    ev = PoseEvaluator(methods=("patch",), object_names={"1": "cup"})  # as from JSON / Hydra
    _feed(ev, _data(), "patch", N)
    assert "| cup |" in evaluator_markdown(ev) and "cup" in ev.to_json()["methods"]["patch"]["objects"]


def test_structured_update_equals_the_positional_form():
    data = _data()
    positional = PoseEvaluator(methods=("patch",))
    _feed(positional, data, "patch", 5)
    structured = PoseEvaluator(methods=("patch",))
    for start in range(0, N, 5):
        sel = torch.arange(N)[start : start + 5]
        d = {k: v[sel] for k, v in data.items()}
        est = PoseEstimates(d["R_pred"], d["t_pred"], d["success"], d["time_ms"])
        batch = {"obj_id": d["obj_id"], "R": d["R_gt"], "t": d["t_gt"], "points": d["points"], "diameter": d["diameter"],
                 "symmetric": d["symmetric"], "K": d["K"], "sym_R": d["sym_R"], "sym_t": d["sym_t"]}  # fmt: skip
        structured.update("patch", est, PoseTargets.from_batch(batch) if start else batch)
    assert json.dumps(structured.to_json(), sort_keys=True) == json.dumps(positional.to_json(), sort_keys=True)
    assert evaluator_markdown(structured) == evaluator_markdown(positional)
    with pytest.raises(TypeError, match="time_ms belongs to the estimates"):
        structured.update("patch", est, batch, time_ms=d["time_ms"])


@pytest.mark.filterwarnings("ignore:The ``compute`` method")
def test_mask_figures_hand_computed():
    """Per ROI IoU (1 for two empty masks), mean predicted / GT cells and the share of empty predictions."""
    gt = torch.zeros(3, 1, 2, 2)
    gt[0, 0, 0] = 1.0  # 2 cells
    gt[1, 0, :, 0] = 1.0  # 2 cells
    pred = torch.zeros(3, 1, 2, 2)
    pred[0, 0, 0, 0], pred[0, 0, 1, 1] = 0.9, 0.7  # 1 of 2 right, 1 wrong: IoU 1/3
    pred[1] = 0.4  # nothing above 0.5: IoU 0
    # ROI 2: both empty: IoU 1
    ev = PoseEvaluator(methods=("patch",), object_names={1: "cup", 4: "fork"})
    ev.update_masks(torch.tensor([1, 4, 4]), pred, gt)
    res = ev.compute()["masks"]
    cup, fork, every = res["objects"][1], res["objects"][4], res["all"]
    assert (cup["rois"], cup["pred_cells"], cup["gt_cells"], cup["empty_pred"]) == (1, 2.0, 2.0, 0.0)
    assert cup["iou"] == pytest.approx(1 / 3)
    assert (fork["rois"], fork["iou"], fork["pred_cells"], fork["empty_pred"]) == (2, 0.5, 0.0, 1.0)
    assert every["iou"] == pytest.approx((1 / 3 + 0 + 1) / 3) and every["empty_pred"] == pytest.approx(2 / 3)
    assert ev.to_json()["masks"]["objects"]["fork"]["obj_id"] == 4
    assert "### Mask head" in evaluator_markdown(ev) and "| fork | 2 | 50.0 |" in evaluator_markdown(ev)
    with pytest.raises(ValueError, match="gt"):
        ev.update_masks(torch.tensor([1, 4, 4]), pred, gt[:, :, :1])
    ev.reset()
    assert ev.compute()["masks"]["all"]["rois"] == 0
