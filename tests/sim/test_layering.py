"""pppkit.sim stands alone: it imports nothing from pppkit.data, and each module states its job."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys

import pppkit.data
import pppkit.sim


def test_sim_does_not_import_data():
    code = "import sys, pppkit.sim; print(sorted(m for m in sys.modules if m.startswith('pppkit.data')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_every_module_states_its_job():
    for package in (pppkit.sim, pppkit.data):
        for info in pkgutil.iter_modules(package.__path__):
            module = importlib.import_module(f"{package.__name__}.{info.name}")
            doc = (module.__doc__ or "").strip()
            assert doc and len(doc.splitlines()[0]) > 20, module.__name__


def test_data_reexports_the_simulator():
    for name in ("Camera", "DEFAULT_CAMERA", "get_object", "render_frame", "SceneConfig", "resolve_objects"):
        assert getattr(pppkit.data, name) is getattr(pppkit.sim, name)
