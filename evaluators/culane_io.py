"""The CULane C++ evaluator's own reading rules (SCNN lane_evaluation ``evaluate.cpp``), not the strict converter.

* The list is read with ``std::getline``: one entry per ``\\n``-separated line, nothing trimmed (a ``\\r`` stays in
  the name); a final newline does not make an extra entry, but an empty line in the middle does.
* Each entry is cut at its **last** ``.`` (the whole entry when there is none) and ``.lines.txt`` is appended; the
  annotation and detection files are ``anno_dir + name`` and ``detect_dir + name``: plain string concatenation,
  so the directories need their trailing ``/`` when the entries have no leading one.
* A lane file that cannot be opened has no lanes (silently; :func:`read_lane_file_or_none` tells it apart from an
  empty file, so that lanebench can say how many files were missing while counting them as the C++ does).
  Each of its lines is one lane, an empty line included (a lane with 0 points); the numbers are read as doubles
  by ``while (ss >> x >> y)``, so reading stops at the first token that is not a number (as libstdc++ parses it:
  ``nan``, ``inf``, ``1e`` and overflowing values fail) and an odd trailing number is dropped.  The C++ then
  stores them as ``Point2f`` (float32); the float64 values are returned here and rounded to float32 by the
  evaluator.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence

import numpy as np

from lanebench.decimal_lines import decimal_kernel, parse_decimal_files

__all__ = ["annotation_name", "parse_lane_line", "read_lane_file", "read_lane_file_or_none", "read_lane_files",
           "read_list"]

# libstdc++ num_get<char>::_M_extract_float in the "C" locale: optional sign, digits with at most one '.', and an
# exponent only after at least one mantissa digit ('e', optional sign, digits).
_NUMBER = re.compile(r"[ \t\n\v\f\r]*([+-]?)([0-9]*)(\.?)([0-9]*)(?:([eE])([+-]?)([0-9]*))?")


def _read_double(text: str, pos: int) -> tuple[float | None, int]:
    """One ``operator>>(double&)``: the value (None on failure) and the position after the consumed characters."""
    m = _NUMBER.match(text, pos)
    sign, intpart, dot, frac, e, esign, edigits = m.groups()
    if not (intpart or frac):
        # no mantissa digit: an exponent is not even looked at; strtod fails on what was collected
        return None, pos
    if e is not None and not edigits:
        return None, pos
    token = f"{sign}{intpart}{dot}{frac}" + (f"e{esign}{edigits}" if e is not None else "")
    value = float(token)
    if math.isinf(value):
        return None, pos  # strtod overflow: libstdc++ sets failbit
    return value, m.end()


def parse_lane_line(text: str) -> np.ndarray:
    """The points the C++ reads from one lane line, as float64 (N, 2).

    >>> parse_lane_line("1 2 3.5 4 7").tolist()
    [[1.0, 2.0], [3.5, 4.0]]
    >>> parse_lane_line("").shape
    (0, 2)
    >>> parse_lane_line("10 20 nan 30 40 50").tolist()
    [[10.0, 20.0]]
    """
    pts: list[float] = []
    pos = 0
    while True:
        x, pos = _read_double(text, pos)
        if x is None:
            break
        y, pos = _read_double(text, pos)
        if y is None:
            break
        pts.append(x)
        pts.append(y)
    return np.array(pts, dtype=np.float64).reshape(-1, 2)


# a line of plain decimal numbers separated by blanks (what every real file holds): parsed in one go
_FAST_LINE = re.compile(r"[ \t]*(?:-?[0-9]+(?:\.[0-9]*)?[ \t]+)*(?:-?[0-9]+(?:\.[0-9]*)?)?[ \t\r]*")


def read_lane_file(path: str) -> list[np.ndarray]:
    """Lanes of one ``.lines.txt`` as the C++ ``read_lane_file`` reads them (missing file: no lanes).

    Returns
    -------
    list of float64 arrays of shape (N, 2); N may be 0 (an empty line).
    """
    lanes = read_lane_file_or_none(path)
    return [] if lanes is None else lanes


def read_lane_file_or_none(path: str) -> list[np.ndarray] | None:
    """As :func:`read_lane_file`, but None when the file cannot be opened (the C++ ``ifstream`` fails: missing,
    a folder, unreadable), where the C++ silently scores no lanes.

    >>> read_lane_file_or_none("/nonexistent/00000.lines.txt") is None
    True
    """
    data = _read_bytes(path)
    return None if data is None else _parse_lanes(data)


def _parse_lanes(data: bytes) -> list[np.ndarray]:
    """The lanes of a file's bytes, by the reference rules above."""
    text = data.decode("latin-1")
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    lanes = []
    for line in lines:
        if _FAST_LINE.fullmatch(line):
            tokens = line.split()
            if len(tokens) % 2:
                tokens.pop()  # the odd trailing number: `while (ss >> x >> y)` never stores it
            lanes.append(np.array(tokens, dtype=np.float64).reshape(-1, 2))
        else:
            lanes.append(parse_lane_line(line))
    return lanes


def _read_bytes(path: str) -> bytes | None:
    """The file's bytes, or None when it cannot be read (missing, a folder, unreadable).  ``os.open`` / ``os.read``
    rather than ``open()``: half the cost per file, which counts for 4,000 small files a second."""
    # ifstream(name.c_str()): the C++ opens the name up to its first NUL byte (a list entry can hold one)
    try:
        fd = os.open(path.split("\x00", 1)[0], os.O_RDONLY)
    except OSError:
        return None
    try:
        chunks = []
        while chunk := os.read(fd, 1 << 16):
            chunks.append(chunk)
    except OSError:  # a folder opens, but reading it fails
        return None
    finally:
        os.close(fd)
    return chunks[0] if len(chunks) == 1 else b"".join(chunks)


def read_lane_files(paths: Sequence[str], *, jit: bool | None = None) -> list[list[np.ndarray] | None]:
    """:func:`read_lane_file_or_none` of many files, the same lanes.

    Parameters
    ----------
    paths:
        The files (a name is cut at its first NUL byte, as the C++ opens it).
    jit:
        Parse the plain files (decimal numbers and blanks, every real file) with the numba kernel of
        ``lanebench.decimal_lines_jit`` when numba can be imported (``None``; ``LANEBENCH_JIT=0`` turns it off), never
        (``False``), always (``True``).  Other files are parsed by the reference rules either way.

    Returns
    -------
    Per file: its lanes (float64 (N, 2) arrays, N may be 0), or ``None`` when it cannot be opened.
    """
    data = [_read_bytes(p) for p in paths]
    kernel = decimal_kernel(jit)
    if kernel is None:
        return [None if d is None else _parse_lanes(d) for d in data]
    fast = parse_decimal_files(kernel, data, strict=False)
    return [None if d is None else (f if f is not None else _parse_lanes(d)) for d, f in zip(data, fast, strict=True)]


def read_list(path: str) -> list[str]:
    """Entries of a list file as ``std::getline`` returns them (``FileNotFoundError`` when it cannot be opened)."""
    with open(path, "rb") as fh:
        text = fh.read().decode("latin-1")
    entries = text.split("\n")
    if entries and entries[-1] == "":
        entries.pop()
    return entries


def annotation_name(entry: str) -> str:
    """``entry`` cut at its last ``.`` plus ``.lines.txt`` (``substr(0, find_last_of(".")) + ".lines.txt"``).

    >>> annotation_name("/driver_100_30frame/05251517_0433.MP4/00000.jpg")
    '/driver_100_30frame/05251517_0433.MP4/00000.lines.txt'
    >>> annotation_name("driver_37_30frame/a.MP4/00060.jpg ")
    'driver_37_30frame/a.MP4/00060.lines.txt'
    >>> annotation_name("noext")
    'noext.lines.txt'
    """
    cut = entry.rfind(".")
    return (entry if cut < 0 else entry[:cut]) + ".lines.txt"
