"""Exception types for mistakes of the user's: :class:`UserError` (a wrong config value) and
:class:`MissingFileError` (a file or folder the user named that does not exist)."""

from __future__ import annotations

__all__ = ["MissingFileError", "UserError"]


class UserError(ValueError):
    """A mistake in the configuration or the input that the user fixes; the message names the fix.

    The command-line tools print its message and exit with status 2, without a traceback
    (``HYDRA_FULL_ERROR=1`` shows it). A ``ValueError``, so code catching that keeps working.
    """


class MissingFileError(UserError, FileNotFoundError):
    """A file or folder the user named (on the command line, in a config, in a dataset) is not there.

    A :class:`UserError`, so the command-line tools print the message (which names the path) and
    exit 2; a ``FileNotFoundError``, so code catching that keeps working. A ``FileNotFoundError``
    raised by anything else (a race between writers, a bug) is not a user error and keeps its
    traceback.
    """
