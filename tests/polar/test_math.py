import math

import pytest
import torch

from pppkit.polar import polarisation_stokes
from pppkit.polar._math import safe_div, safe_sqrt

NAN = math.nan


def _both_paths(fn, *args):
    """fn on inputs that need no gradient (fast kernels) and on inputs that do (where-based)."""
    fast = fn(*args)
    tracked = [a.detach().clone().requires_grad_(True) for a in args]
    slow = fn(*tracked)
    return fast, slow.detach(), slow, tracked


def test_safe_div_same_values_with_and_without_autograd():
    num = torch.tensor([1.0, -2.0, 0.0, 3.0, NAN, 1.0, 0.0], dtype=torch.float64)
    den = torch.tensor([2.0, 0.0, 0.0, -4.0, 1.0, NAN, 5.0], dtype=torch.float64)
    fast, slow, out, (n, d) = _both_paths(safe_div, num, den)
    expected = torch.tensor([0.5, 0.0, 0.0, -0.75, NAN, NAN, 0.0], dtype=torch.float64)
    assert torch.equal(fast.isnan(), expected.isnan()) and torch.equal(slow.isnan(), expected.isnan())
    ok = ~expected.isnan()
    assert torch.equal(fast[ok], expected[ok]) and torch.equal(slow[ok], expected[ok])
    out[ok].sum().backward()
    assert torch.isfinite(n.grad[ok]).all() and torch.isfinite(d.grad[ok]).all()


def test_safe_sqrt_same_values_with_and_without_autograd():
    x = torch.tensor([4.0, 0.0, -1.0, 2.25, NAN], dtype=torch.float64)
    fast, slow, out, (xt,) = _both_paths(safe_sqrt, x)
    expected = torch.tensor([2.0, 0.0, 0.0, 1.5, NAN], dtype=torch.float64)
    for got in (fast, slow):
        assert torch.equal(got[:4], expected[:4]) and got[4].isnan()
    out[:4].sum().backward()
    assert xt.grad[:4].tolist() == [0.25, 0.0, 0.0, 1.0 / 3.0]  # zero, not inf, at x <= 0


def test_forward_model_identical_with_and_without_autograd():
    g = torch.Generator().manual_seed(0)
    n = torch.randn(2, 3, 5, 7, generator=g, dtype=torch.float64)
    n[:, :, 0, 0] = 0.0  # background pixel
    v = torch.nn.functional.normalize(
        torch.randn(2, 3, 5, 7, generator=g, dtype=torch.float64) * 0.2
        + torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).view(1, 3, 1, 1),
        dim=1,
    )
    d, s = (torch.rand(2, 3, 5, 7, generator=g, dtype=torch.float64) for _ in range(2))
    fast, slow, *_ = _both_paths(lambda *a: polarisation_stokes(a[0], a[1], 1.5, a[2], a[3]), n, v, d, s)
    assert fast.shape == (2, 3, 3, 5, 7)
    assert torch.equal(fast, slow)
    with torch.no_grad():
        assert torch.equal(polarisation_stokes(n, v, 1.5, d, s), fast)


@pytest.mark.parametrize("fn", [safe_div, safe_sqrt])
def test_fast_path_leaves_inputs_alone(fn):
    args = [torch.tensor([1.0, 0.0, -1.0]) for _ in range(fn.__code__.co_argcount)]
    before = [a.clone() for a in args]
    fn(*args)
    assert all(torch.equal(a, b) for a, b in zip(args, before))
