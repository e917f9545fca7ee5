"""Progress bars for long commands (``lanebench evaluate``, ``lanebench show``): on stderr, only on a terminal.

A command opens one bar with :func:`progress_bar`; the per-image work that :mod:`lanebench.parallel` runs inside
the ``with`` block announces its items (:meth:`Bar.add`) and ticks them off as chunks finish (:meth:`Bar.advance`),
so an evaluator shows progress without knowing about bars.  The bar lives in a context variable (as
``lanebench.parallel``'s cluster and joblib's own ``parallel_config``): it holds only inside the ``with`` block of
the thread that opened it.  tqdm is imported only when a bar is shown.
"""

from __future__ import annotations

import contextlib
import contextvars
import sys
from collections.abc import Iterator
from typing import Any, TextIO

__all__ = ["Bar", "current", "progress_bar", "wanted"]


class Bar:
    """A bar whose total grows as work is announced (one command may run several evaluations in a row)."""

    def __init__(self, tqdm_bar: Any) -> None:
        self._bar = tqdm_bar

    @property
    def total(self) -> int:
        return int(self._bar.total or 0)

    @property
    def done(self) -> int:
        return int(self._bar.n)

    def add(self, n: int) -> None:
        """``n`` more items to do."""
        self._bar.total = self.total + int(n)
        self._bar.refresh()

    def advance(self, n: int = 1) -> None:
        """``n`` items done."""
        self._bar.update(int(n))


_CURRENT: contextvars.ContextVar[Bar | None] = contextvars.ContextVar("lanebench_progress", default=None)


def current() -> Bar | None:
    """The bar of the innermost :func:`progress_bar` block (None outside one, or when it shows nothing)."""
    return _CURRENT.get()


def wanted(no_progress: bool = False, stream: TextIO | None = None) -> bool:
    """Whether to show a bar: not with ``--no-progress``, and only when ``stream`` (stderr) is a terminal.

    >>> wanted(True)
    False
    """
    if no_progress:
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or odd stream
        return False


@contextlib.contextmanager
def progress_bar(desc: str, *, enabled: bool, unit: str = "image",
                 stream: TextIO | None = None) -> Iterator[Bar | None]:
    """A bar on ``stream`` (stderr) for the ``with`` block when ``enabled``, else None; either way the work
    inside sees exactly this choice through :func:`current` (an outer bar is hidden while a disabled one holds)."""
    if not enabled:
        token = _CURRENT.set(None)
        try:
            yield None
        finally:
            _CURRENT.reset(token)
        return
    from tqdm import tqdm

    raw = tqdm(total=0, desc=desc, unit=unit, file=sys.stderr if stream is None else stream, dynamic_ncols=True,
               leave=False)
    bar = Bar(raw)
    token = _CURRENT.set(bar)
    try:
        yield bar
    finally:
        _CURRENT.reset(token)
        raw.close()
