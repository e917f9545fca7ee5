"""An advisory lock file held while a folder is being written (a second writer is refused, not queued)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["exclusive_lock"]


@contextlib.contextmanager
def exclusive_lock(path: str | os.PathLike[str], busy: BaseException, *, chain: bool = True) -> Iterator[None]:
    """Hold a non-blocking exclusive ``flock`` on ``path`` (created if absent, removed on exit).

    Raises ``busy`` when another process holds it (caused by the ``BlockingIOError`` when ``chain``, else with the
    context suppressed).  Where ``fcntl`` is missing (Windows) the file is made but nothing is locked.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     with exclusive_lock(Path(d) / ".lock", RuntimeError("busy")):
    ...         print(sorted(p.name for p in Path(d).iterdir()))
    ...     print(sorted(Path(d).iterdir()))
    ['.lock']
    []
    """
    path = Path(path)
    with open(path, "a+b") as fh:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: no advisory lock
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError as exc:
                raise busy from (exc if chain else None)
        try:
            yield
        finally:
            path.unlink(missing_ok=True)
