"""Errors raised on bad input, and the bookkeeping of skipped input.

Every parser in lanebench raises :class:`LaneFormatError` for malformed input: one exception type that carries the
file, the line number (1-based, ``None`` when the problem is not tied to a line) and the reason.  With
``on_error="skip"`` the readers record the problem in a :class:`SkipLog` instead and go on with the next frame, so
that nothing is dropped silently: the CLI prints the log's summary at the end.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

OnError = Literal["raise", "skip"]


class LaneFormatError(ValueError):
    """Malformed benchmark input.

    Parameters
    ----------
    path:
        The file that holds the bad input.
    line:
        1-based line number, or ``None`` when the problem concerns the whole file.
    reason:
        What is wrong, in words a user can act on.
    kind:
        A short, location-free name of the problem used to group skipped frames in :meth:`SkipLog.summary`
        (default: the reason itself).  Set it when the reason names a particular file or value.

    Examples
    --------
    >>> str(LaneFormatError("labels.json", 3, "lane 2 has 47 x values but h_samples has 48"))
    'labels.json:3: lane 2 has 47 x values but h_samples has 48'
    """

    def __init__(self, path: str, line: int | None, reason: str, *, kind: str | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.reason = reason
        self.kind = kind or reason
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {reason}")

    def __reduce__(self):  # keep the fields when the error crosses a process boundary (joblib)
        return (_rebuild_error, (type(self), self.path, self.line, self.reason, self.kind))


def _rebuild_error(cls: type, path: str, line: int | None, reason: str, kind: str) -> LaneFormatError:
    err = cls.__new__(cls)
    LaneFormatError.__init__(err, path, line, reason, kind=kind)
    return err


class OfficialToolError(LaneFormatError):
    """Input that an official tool cannot process: it crashes on it, so there is no official number.

    A :class:`~lanebench.errors.LaneFormatError` (file, line, reason) with one more field, ``original``: the
    exception the original script raises on this input (e.g. ``"AssertionError"`` for a lane that lies above
    row 300 only in LLAMAS, ``"FileNotFoundError"`` for a missing prediction file).

    >>> err = OfficialToolError("a.json", None, "no marker in lane 'l0'", original="ValueError")
    >>> str(err), err.original
    ("a.json: no marker in lane 'l0' (the official script fails here with ValueError)", 'ValueError')
    """

    def __init__(self, path: str, line: int | None, reason: str, *, original: str) -> None:
        self.original = original
        suffix = f" (the official script fails here with {original})"
        super().__init__(path, line, reason if reason.endswith(suffix) else reason + suffix)

    def __reduce__(self):  # keep every field across process boundaries (joblib workers)
        return (_rebuild_official_error, (self.path, self.line, self.reason, self.original))


def _rebuild_official_error(path: str, line: int | None, reason: str, original: str) -> OfficialToolError:
    return OfficialToolError(path, line, reason, original=original)


@dataclass
class SkipLog:
    """What a reader skipped under ``on_error="skip"``, and why.

    >>> log = SkipLog()
    >>> log.add(LaneFormatError("a.json", 2, "truncated JSON"))
    >>> log.count, log.summary()
    (1, 'skipped 1 frame(s): 1 x truncated JSON')
    """

    errors: list[LaneFormatError] = field(default_factory=list)

    def add(self, error: LaneFormatError) -> None:
        """Record one skipped frame."""
        self.errors.append(error)

    @property
    def count(self) -> int:
        """Number of skipped frames."""
        return len(self.errors)

    def summary(self, *, most: int = 8) -> str:
        """One line: how many frames were skipped, grouped by the kind of problem (the ``most`` commonest)."""
        if not self.errors:
            return "skipped 0 frames"
        kinds = Counter(e.kind for e in self.errors).most_common()
        parts = ", ".join(f"{n} x {k}" for k, n in kinds[:most])
        if len(kinds) > most:
            rest = sum(n for _, n in kinds[most:])
            parts += f", {rest} x {len(kinds) - most} other kinds of problem"
        return f"skipped {self.count} frame(s): {parts}"


def handle(error: LaneFormatError, on_error: OnError, log: SkipLog | None) -> None:
    """Raise ``error`` or record it, as ``on_error`` says.

    >>> handle(LaneFormatError("x", 1, "bad"), "skip", None)
    Traceback (most recent call last):
    ...
    ValueError: on_error='skip' needs a SkipLog to record what was skipped
    """
    if on_error == "raise":
        raise error
    if on_error != "skip":
        raise ValueError(f"on_error must be 'raise' or 'skip', not {on_error!r}")
    if log is None:
        raise ValueError("on_error='skip' needs a SkipLog to record what was skipped")
    log.add(error)
