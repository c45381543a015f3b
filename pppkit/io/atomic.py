"""Atomic file writes that concurrent writers cannot break.

Two study jobs reading the same rendered dataset both bring it up to date, and so both rewrite
its JSON files. A temporary name fixed per file (``.scene_gt.json.tmp``) lets one writer rename
the other's half-written file, or find its own gone. :func:`atomic_path` gives each write its own
temporary name beside the target (same folder, so the rename is atomic): the last complete write
wins and a reader always sees a whole file. A writer killed mid-write (SIGKILL: no cleanup runs)
leaves its temporary behind; :func:`remove_stale_temporaries` removes those of processes that
are gone (a resumed render calls it), never those of a live writer.
"""

from __future__ import annotations

import os
import re
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "remove_stale_temporaries"]

_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{12}\.tmp(\.\w+)?$")


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path``, unique to this write; renamed onto ``path`` when the block succeeds.

    Args:
        path: the file to write.
        suffix: end of the temporary name (``".tmp.png"`` where a writer picks the format by extension).

    Yields:
        The temporary path to write to. If the block raises, the temporary file is removed and
        ``path`` is left as it was.

    Example:
        >>> import tempfile
        >>> target = Path(tempfile.mkdtemp()) / "a.json"
        >>> with atomic_path(target) as tmp:
        ...     _ = tmp.write_text("{}")
        >>> target.read_text(), [p.name for p in target.parent.iterdir()]
        ('{}', ['a.json'])
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:12]}{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, killed but not yet reaped by its parent, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    stat = Path(f"/proc/{pid}/stat")
    try:  # Linux: the state follows the parenthesised command name
        return stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def remove_stale_temporaries(folder: str | Path) -> list[Path]:
    """Remove the temporaries :func:`atomic_path` left in ``folder`` (not recursive) for processes no longer running.

    Returns:
        The removed paths. Temporaries of live processes (a concurrent writer) are kept.
    """
    removed = []
    for p in Path(folder).glob(".*.tmp*"):
        match = _TEMPORARY.match(p.name)
        if match and not _alive(int(match["pid"])):
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed
