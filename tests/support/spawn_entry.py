"""Entry point of spawned test workers: run a function of a test module loaded by its file path.

A spawned child starts a fresh interpreter and unpickles its target by module name; test modules
are imported by path (``--import-mode=importlib``) and have none, so the child loads the module
from its file and calls the function there.
"""

from __future__ import annotations

import importlib.util
from typing import Any


def run(rank: int, path: str, name: str, *args: Any) -> None:
    spec = importlib.util.spec_from_file_location("_spawned_test_module", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    getattr(module, name)(rank, *args)
