"""Atomic file writes that concurrent writers cannot break.

Two study jobs reading the same rendered dataset both bring it up to date, and so both rewrite
its JSON files. A temporary name fixed per file (``.scene_gt.json.tmp``) lets one writer rename
the other's half-written file, or find its own gone. :func:`atomic_path` gives each write its own
temporary name beside the target (same folder, so the rename is atomic): the last complete write
wins and a reader always sees a whole file.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path"]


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
