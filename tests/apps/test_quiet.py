"""Quiet tools: third-party INFO logging off by default, on with verbose=true; pppkit-export prints its result, not 450 lines."""

from __future__ import annotations

import logging
import subprocess
import sys
import warnings

import pytest
import torch
from lit_support import compose

from pppkit.apps.verbosity import QUIET_LOGGERS, quiet_unless_verbose, set_verbosity
from pppkit.config import plain


@pytest.fixture
def root_at_info():
    """The root logger as Hydra's job logging sets it: INFO, one handler (records collected)."""
    records: list[logging.LogRecord] = []

    class Collect(logging.Handler):
        def emit(self, record):
            records.append(record)

    root, handler = logging.getLogger(), Collect()
    old_level = root.level
    root.setLevel(logging.INFO)
    root.addHandler(handler)
    yield records
    root.removeHandler(handler)
    root.setLevel(old_level)
    set_verbosity(True)  # leave the loggers as they were (NOTSET)


@pytest.mark.parametrize("verbose", [False, True])
def test_third_party_info_is_off_unless_verbose(root_at_info, verbose):
    @quiet_unless_verbose
    def main(cfg):
        logging.getLogger("onnx_ir.passes.common.initializer_deduplication").info("deduplicated")
        logging.getLogger("lightning.pytorch.utilities.rank_zero").info("GPU available: False")
        logging.getLogger("onnxscript.optimizer").warning("a real warning")
        logging.getLogger("pppkit.something").info("our own progress")

    main({"verbose": verbose})
    got = [r.getMessage() for r in root_at_info]
    quiet = ["a real warning", "our own progress"]
    assert got == (["deduplicated", "GPU available: False", *quiet] if verbose else quiet)


def test_the_quiet_loggers_are_the_noisy_ones():
    assert {"onnx_ir", "onnxscript", "lightning.pytorch.utilities.rank_zero"} <= set(QUIET_LOGGERS)


def test_export_parity_check_warns_nothing_for_outputs_that_need_grad():
    from pppkit.models import INPUT_NAMES, example_inputs, max_abs_differences
    from pppkit.models.export import PoseGraph

    net = _tiny_net()
    inputs = example_inputs(net, batch=2)
    outputs = [o.requires_grad_() for o in PoseGraph(net)(*(inputs[k] for k in INPUT_NAMES))]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        diffs = max_abs_differences(net, outputs, inputs)
    assert max(diffs.values()) == 0.0


def _tiny_net():
    from pppkit.config import instantiate_config

    torch.manual_seed(0)
    return instantiate_config(compose("train", ["model/size=tiny"]).model).eval()


@pytest.mark.slow
def test_pppkit_export_prints_its_result_and_little_else(tmp_path):
    """The command as a user runs it (Hydra's job logging at INFO): was 456 lines, 444 of them INFO records."""
    net = _tiny_net()
    ckpt = tmp_path / "tiny.ckpt"
    model_cfg = plain(compose("train", ["model/size=tiny"]).model)
    torch.save(
        {"state_dict": {f"net.{k}": v for k, v in net.state_dict().items()}, "hyper_parameters": {"model": model_cfg}},
        ckpt,
    )
    code = "import sys; sys.argv = ['pppkit-export'] + sys.argv[1:]; from pppkit.apps.cli import export; export()"
    proc = subprocess.run(
        [sys.executable, "-c", code, f"ckpt={ckpt}", "hydra.run.dir=run"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = (proc.stdout + proc.stderr).strip().splitlines()
    assert len(lines) <= 3, "\n".join(lines[:40])
    assert lines[-1].startswith('{"checkpoint"') and "max_abs_diff" in lines[-1]
