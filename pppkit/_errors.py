"""One exception type for mistakes of the user's (a wrong config value, a missing folder): :class:`UserError`."""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(ValueError):
    """A mistake in the configuration or the input that the user fixes; the message names the fix.

    The command-line tools print its message and exit with status 2, without a traceback
    (``HYDRA_FULL_ERROR=1`` shows it). A ``ValueError``, so code catching that keeps working.
    """
