"""compile_for_training: modules compiled in place, names kept (compiled steps against eager: test_bf16_training.py)."""

from __future__ import annotations

import pytest
from torch import nn

from pppkit.models import compile_for_training


def test_compiles_every_module_in_place(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(nn.Module, "compile", lambda self, **kw: calls.append((self, kw)))
    a, b = nn.Linear(2, 2), nn.Linear(2, 1)
    assert compile_for_training(a, b) == (a, b)
    assert calls == [(a, {"dynamic": False}), (b, {"dynamic": False})]  # specialised on the batch size by default
    calls.clear()
    compile_for_training(a, dynamic=None, mode="max-autotune-no-cudagraphs")
    assert calls == [(a, {"dynamic": None, "mode": "max-autotune-no-cudagraphs"})]


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="at least one module"):
        compile_for_training()
    with pytest.raises(TypeError, match=r"modules\[1\].*Module"):
        compile_for_training(nn.Linear(1, 1), lambda x: x)
