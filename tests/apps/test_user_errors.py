"""User errors at the command line: one message naming the fix, exit status 2, no traceback (HYDRA_FULL_ERROR=1 keeps it)."""

from __future__ import annotations

import sys

import pytest

from pppkit import UserError
from pppkit.apps import cli

COMMANDS = {"train": "pppkit-train", "evaluate": "pppkit-eval"}


def _main(entry: str, args: list[str], monkeypatch, tmp_path):
    """Run a CLI in this process as its console script would (Hydra's run directory under ``tmp_path``)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [COMMANDS[entry], *args, "hydra.run.dir=run", "hydra/job_logging=none"])
    return getattr(cli, entry)()


@pytest.mark.parametrize(
    ("entry", "args", "message"),
    [
        ("train", ["data=layout"], "data.root is required: pppkit-train data=layout data.root=/path/to/dataset\n"),
        (
            "train",
            ["data=layout", "data.root=/no/such/dataset"],
            "data.root=/no/such/dataset: the folder does not exist; point data.root at a dataset",
        ),
        ("evaluate", ["ckpt=x.ckpt", "model=pppnet"], "pppkit-eval takes the model from the checkpoint"),
        ("evaluate", [], "ckpt is required: pppkit-eval ckpt=..."),
        ("evaluate", ["ckpt=/no/such.ckpt"], "checkpoint not found: /no/such.ckpt"),
    ],
)
def test_a_user_error_prints_the_fix_and_exits_2_without_a_traceback(
    entry, args, message, monkeypatch, tmp_path, capsys
):
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    with pytest.raises(SystemExit) as exit_info:
        _main(entry, args, monkeypatch, tmp_path)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{COMMANDS[entry]}: error: ") and message in err, err
    assert "Traceback" not in err


def test_hydra_full_error_keeps_the_traceback(monkeypatch, tmp_path):
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(UserError, match="data.root is required"):
        _main("train", ["data=layout"], monkeypatch, tmp_path)


def test_the_dataset_errors_are_user_errors():
    from pppkit.data import DatasetMismatchError
    from pppkit.inference import CheckpointError

    assert issubclass(DatasetMismatchError, UserError) and issubclass(CheckpointError, UserError)
    assert issubclass(UserError, ValueError)


def test_the_demo_and_annotate_exit_2_naming_the_fix(monkeypatch, tmp_path, capsys):
    from pppkit.apps import annotate, demo

    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["demo.py"])  # python -m pppkit.apps.demo: not the console-script name
    with pytest.raises(SystemExit) as exit_info:
        demo.main(["--out", str(tmp_path / "demo"), "data=layout"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("pppkit-demo: error: data.root is required"), err
    assert not (tmp_path / "demo").exists() or not any((tmp_path / "demo").rglob("*.ckpt"))

    monkeypatch.setattr(sys, "argv", ["pppkit-annotate", "hydra.run.dir=run", "hydra/job_logging=none"])
    with pytest.raises(SystemExit) as exit_info:
        annotate.annotate()
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.startswith("pppkit-annotate: error: root is required: pppkit-annotate root=")


def test_a_missing_file_the_user_named_exits_2_but_a_lost_internal_file_keeps_its_traceback(monkeypatch, capsys):
    from pppkit import MissingFileError
    from pppkit.apps.errors import exit_on_user_error

    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    assert issubclass(MissingFileError, UserError) and issubclass(MissingFileError, FileNotFoundError)

    @exit_on_user_error(command="pppkit-x")
    def named(path: str) -> None:
        raise MissingFileError(f"{path}: file not found")

    @exit_on_user_error(command="pppkit-x")
    def lost(path: str) -> None:
        open(path)  # a file the tool expected to have written: a bug, not the user's mistake

    with pytest.raises(SystemExit) as exit_info:
        named("/no/such.json")
    assert exit_info.value.code == 2
    assert capsys.readouterr().err == "pppkit-x: error: /no/such.json: file not found\n"
    with pytest.raises(FileNotFoundError) as raised:
        lost("/no/such/tmp.json")
    assert not isinstance(raised.value, UserError)
