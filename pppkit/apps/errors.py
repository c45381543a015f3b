"""User errors at the command line: the message and exit status 2, no traceback (``HYDRA_FULL_ERROR=1`` keeps it).

:func:`exit_on_user_error` wraps a CLI's task function (inside ``hydra.main``, which would
otherwise print a traceback and exit 1). A user error is a :class:`pppkit.UserError` (its
subclasses :class:`~pppkit.data.DatasetMismatchError` and :class:`~pppkit.inference.CheckpointError`
included), a mandatory config value left unset (``???``: the message names the override), or
a file the user named that does not exist (:class:`pppkit.MissingFileError`, a ``UserError``
whose message names the file). Anything else is a bug and keeps its traceback, a plain
``FileNotFoundError`` included (a file pppkit itself wrote and lost is not the user's mistake).
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from omegaconf.errors import MissingMandatoryValue

from pppkit._errors import UserError

__all__ = ["command_name", "exit_on_user_error", "missing_value_message"]

F = TypeVar("F", bound=Callable[..., Any])
EXIT_USER_ERROR = 2


def command_name(default: str = "pppkit-train") -> str:
    """The command being run (``pppkit-train``, ...; ``default`` outside a pppkit command, e.g. ``python -m``)."""
    name = Path(sys.argv[0]).name if sys.argv else ""
    return name if name.startswith("pppkit-") else default


def missing_value_message(key: str, command: str | None = None) -> str:
    """What to say about a mandatory config value left unset (``command``: default :func:`command_name`).

    Example:
        >>> missing_value_message("ckpt").split(":")[0]
        'ckpt is required'
    """
    return f"{key} is required: {command or command_name()} {key}=..."


def exit_on_user_error(main: F | None = None, *, command: str = "pppkit-train") -> Any:
    """Wrap a CLI entry: a user error prints ``<command>: error: <message>`` on stderr and exits 2.

    Use it bare (``@exit_on_user_error``) or with the name the command has when it is not run
    under its console-script name (``@exit_on_user_error(command="pppkit-demo")`` for ``python -m``).
    """
    if main is None:
        return functools.partial(exit_on_user_error, command=command)

    @functools.wraps(main)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return main(*args, **kwargs)
        except (UserError, MissingMandatoryValue) as err:
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            name = command_name(command)
            message = missing_value_message(err.full_key, name) if isinstance(err, MissingMandatoryValue) else str(err)
            print(f"{name}: error: {message}", file=sys.stderr)
            sys.exit(EXIT_USER_ERROR)

    return wrapper
