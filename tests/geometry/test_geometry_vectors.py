"""normalize_vectors: the values of F.normalize along any dimension, finite at zero, any dtype."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from pppkit.geometry import normalize_vectors


@pytest.mark.parametrize(("shape", "dim"), [((4, 3, 5, 6), 1), ((3, 7, 2), 0), ((10, 3), -1), ((2, 5, 3), 2)])
def test_values_equal_torch_normalize(shape: tuple[int, ...], dim: int) -> None:
    x = torch.randn(*shape, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    out = normalize_vectors(x, dim=dim)
    torch.testing.assert_close(out, F.normalize(x, dim=dim), rtol=1e-14, atol=1e-15)
    torch.testing.assert_close(torch.linalg.vector_norm(out, dim=dim), torch.ones(()).expand_as(x.sum(dim)).double())


def test_analytic_and_eps() -> None:
    x = torch.tensor([[3.0, 0.0, 4.0], [1e-8, 0.0, 0.0]])
    out = normalize_vectors(x, dim=1, eps=1e-6)
    # the second vector is shorter than eps: divided by eps, as F.normalize does
    torch.testing.assert_close(out, torch.tensor([[0.6, 0.0, 0.8], [1e-2, 0.0, 0.0]]))


def test_zero_vectors_stay_zero_with_finite_gradients() -> None:
    x = torch.zeros(2, 3, 2, 2, dtype=torch.float64, requires_grad=True)
    out = normalize_vectors(x, dim=1)
    assert torch.equal(out, torch.zeros_like(out))
    (grad,) = torch.autograd.grad(out.sum(), x)
    assert torch.isfinite(grad).all()


def test_gradcheck() -> None:
    x = torch.randn(2, 3, 3, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(1)).requires_grad_()
    assert torch.autograd.gradcheck(lambda v: normalize_vectors(v, dim=1), (x,))


def test_gradient_equals_torch_normalize() -> None:
    x = torch.randn(3, 3, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    weights = torch.randn_like(x)
    grads = []
    for fn in (lambda v: normalize_vectors(v, dim=1), lambda v: F.normalize(v, dim=1)):
        v = x.clone().requires_grad_()
        grads.append(torch.autograd.grad((fn(v) * weights).sum(), v)[0])
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("dtype", [torch.bfloat16, torch.float16])
def test_half_precision_normalised_in_float32(dtype: torch.dtype) -> None:
    x = (torch.randn(4, 3, 8, generator=torch.Generator().manual_seed(3)) * 300).to(dtype)
    out = normalize_vectors(x, dim=1)
    assert out.dtype == dtype
    exact = F.normalize(x.double(), dim=1)
    # one rounding to the dtype: the error of the output's own precision, not that of a sum in it
    assert (out.double() - exact).abs().max() <= torch.finfo(dtype).eps


def test_refuses_integer_input() -> None:
    with pytest.raises(TypeError, match="floating-point"):
        normalize_vectors(torch.ones(2, 3, dtype=torch.int64))
