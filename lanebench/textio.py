"""Reading input text and JSON so that every failure names the file and the line.

* :func:`read_text` / :func:`iter_lines`: UTF-8 text (universal newlines, as Python's ``open()`` reads it, which
  is what the official Python tools do); a byte that is not UTF-8 raises
  :class:`~lanebench.errors.LaneFormatError` ``'<file>:<line>: not UTF-8 text (byte 0x.. at column N)'``
  instead of a bare ``'utf-8' codec can't decode ...`` without a file name.
* :func:`loads_json`: ``json.loads`` whose ``JSONDecodeError`` and ``RecursionError`` (a line of 200,000 ``[``:
  the standard parser recurses once per level) become a ``LaneFormatError`` at the file's line.

Standard library only.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from typing import Any

from lanebench.errors import LaneFormatError

__all__ = ["iter_lines", "loads_json", "read_text", "utf8_error"]


def utf8_error(path: str | os.PathLike[str]) -> LaneFormatError:
    """The error for the first byte of ``path`` that is not UTF-8: its line, its column and the byte."""
    where = os.fspath(path)
    with open(where, "rb") as fh:
        for lineno, raw in enumerate(fh, start=1):
            try:
                raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                return LaneFormatError(where, lineno, f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at column "
                                                      f"{exc.start + 1}: {exc.reason})", kind="not UTF-8 text")
    return LaneFormatError(where, None, "not UTF-8 text", kind="not UTF-8 text")  # split across a line end


def read_text(path: str | os.PathLike[str], *, newline: str | None = None) -> str:
    """The UTF-8 text of ``path`` (``newline`` as :func:`open`); bad bytes raise :class:`LaneFormatError`."""
    try:
        with open(path, encoding="utf-8", newline=newline) as fh:
            return fh.read()
    except UnicodeDecodeError:
        raise utf8_error(path) from None


def iter_lines(path: str | os.PathLike[str]) -> Iterator[tuple[int, str]]:
    """``(line number, line)`` of a UTF-8 text file, streamed (universal newlines, the line end kept).

    A byte that is not UTF-8 raises :class:`LaneFormatError` at its line (the lines before it are yielded).
    """
    with open(path, encoding="utf-8") as fh:
        try:
            yield from enumerate(fh, start=1)
        except UnicodeDecodeError:
            raise utf8_error(path) from None


class _NotFinite(ValueError):
    """A number ``json.loads`` would turn into NaN or an infinity (raised from its number hooks)."""

    def __init__(self, literal: str) -> None:
        super().__init__(literal)
        self.literal = literal


def _finite_float(literal: str) -> float:
    value = float(literal)
    if value != value or value in (float("inf"), float("-inf")):  # 1e309 overflows to inf
        raise _NotFinite(literal)
    return value


def _no_constant(literal: str) -> float:
    raise _NotFinite(literal)  # NaN, Infinity, -Infinity


def loads_json(text: str, *, path: str, line: int | None, finite: bool = False) -> Any:
    """``json.loads(text)``; malformed or too deeply nested JSON raises :class:`LaneFormatError` at ``path:line``.

    The standard parser recurses once per ``[`` / ``{`` and stops with ``RecursionError`` (it checks the depth,
    it does not overflow the stack), which is reported here like any other malformed line.  With ``finite`` a
    number that is not finite (``NaN``, ``Infinity``, or one too large for a float such as ``1e309``) is an
    error too, at the line it is on (``line`` when given): for readers that keep the raw values of a record,
    which the index writer (strict JSON) could not write.

    >>> loads_json('[1e309]', path="f.json", line=None, finite=True)
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: f.json:1: number 1e309 is not finite (NaN or too large for a float)

    >>> loads_json('{"a": [1, 2]}', path="f.json", line=3)
    {'a': [1, 2]}
    >>> loads_json("[" * 200_000, path="f.json", line=3)
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: f.json:3: JSON nested too deeply
    """
    try:
        if finite:
            return json.loads(text, parse_float=_finite_float, parse_constant=_no_constant)
        return json.loads(text)
    except _NotFinite as exc:
        at = line if line is not None else text.count("\n", 0, max(text.find(exc.literal), 0)) + 1
        raise LaneFormatError(path, at, f"number {exc.literal[:40]} is not finite (NaN or too large for a float)",
                              kind="number not finite") from None
    except json.JSONDecodeError as exc:
        at = line if line is not None else exc.lineno
        raise LaneFormatError(path, at, f"invalid JSON: {exc.msg} at column {exc.colno}", kind="invalid JSON") from None
    except RecursionError:
        raise LaneFormatError(path, line, "JSON nested too deeply", kind="JSON nested too deep") from None
