"""Reading CurveLanes labels and predictions as each de-facto scorer reads them.

CondLaneNet (LaneMetricCore):
    ``prepare_curvelanes_datasets.py::prepare_labels`` writes each lane's values with ``print(v, end=' ')``
    (``str(v)`` and a space: strings verbatim, numbers as Python prints them) and a newline *between* lanes;
    ``common.py::parse_anno`` reads the file back with ``readlines()``, ``strip()``, ``split(' ')`` and
    ``float()`` on every token, pairing consecutive values (an odd last value is ignored).  So an empty lane
    that is the last one vanishes, an empty lane anywhere else is an empty line and ``float('')`` raises, and a
    token ``float()`` refuses (``"700,0"``) raises.  :func:`condlanenet_lanes` does exactly that on the text it
    builds, so the lanes (and the errors, message included) are the original's.  Predictions are stored in the
    same JSON format and read the same way (CondLaneNet has no prediction file format).

UFLDv2 (C++):
    ``make_curvelane_as_culane_test.py::read_label``: ``float(pt['x'])`` etc. on every value (so ``"700,0"``
    raises there), scaled and sorted (:func:`lanebench.evaluators.curvelanes_ufld.to_reference_frame`); every
    lane becomes one line, an empty lane an empty line that the C++ counts as a lane of 0 points.

Both read the image size from the image (``cv2.imread`` / ``imagesize.get``); lanebench takes it from the JPEG
header or an image-size file (:mod:`lanebench.converters.curvelanes_sizes`).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError, OfficialToolError
from lanebench.textio import read_text

__all__ = ["OriginalCrash", "condlanenet_lanes", "condlanenet_text", "load_json", "ufld_lanes"]


class OriginalCrash(OfficialToolError):
    """Input on which the original scorer stops with an exception: the message says where and how, ``original``
    names the exception (an :class:`~lanebench.errors.OfficialToolError`, as the other evaluators raise)."""

    def __init__(self, path: str, line: int | None, reason: str, *, original: str, kind: str | None = None) -> None:
        super().__init__(path, line, reason, original=original)
        if kind is not None:
            self.kind = kind

    def __reduce__(self):  # keep the class and every field across process boundaries (joblib workers)
        return (_rebuild_crash, (self.path, self.line, self.reason, self.original, self.kind))


def _rebuild_crash(path: str, line: int | None, reason: str, original: str, kind: str) -> OriginalCrash:
    return OriginalCrash(path, line, reason, original=original, kind=kind)


def load_json(path: str) -> Any:
    """A label or prediction file as ``json.load`` reads it; malformed JSON raises ``LaneFormatError``."""
    try:
        return json.loads(read_text(path))  # read_text: a byte that is not UTF-8 names its line
    except json.JSONDecodeError as exc:
        raise LaneFormatError(path, exc.lineno, f"not valid JSON: {exc.msg}", kind="not valid JSON") from None
    except RecursionError:
        raise LaneFormatError(path, None, "JSON nested too deeply", kind="JSON nested too deep") from None


def _lines_of(doc: Any, path: str, who: str) -> list:
    if not isinstance(doc, dict) or not isinstance(doc.get("Lines"), list):
        raise LaneFormatError(path, None, f'expected an object with a "Lines" list ({who} would fail here)',
                              kind="no Lines list")
    return doc["Lines"]


def _coord(p: Any, key: str, path: str, who: str, i: int, j: int) -> Any:
    try:
        return p[key]
    except (KeyError, TypeError, IndexError) as exc:
        raise OriginalCrash(path, None, f"lane {i} point {j}: {who} raises {type(exc).__name__}: {exc} reading "
                            f"{key!r}", original=type(exc).__name__,
                            kind=f"{who} crashes on a malformed point") from None


def _lane_rows(doc: Any, path: str) -> list[str]:
    """One text row per lane as ``prepare_labels`` prints it: ``str(v) + ' '`` for each x and y."""
    lines = _lines_of(doc, path, "prepare_labels")
    rows = []
    for i, lane in enumerate(lines):
        try:
            vals = [str(v) for p in lane for v in (p["x"], p["y"])]
        except (KeyError, TypeError, IndexError):
            if not isinstance(lane, list):
                raise OriginalCrash(path, None, f"lane {i} is a {type(lane).__name__}, not a list of points: "
                                    "prepare_labels fails on it", original="TypeError",
                                    kind="prepare_labels crashes") from None
            vals = []
            for j, p in enumerate(lane):  # find the point that fails and say which
                vals.append(str(_coord(p, "x", path, "prepare_labels", i, j)))
                vals.append(str(_coord(p, "y", path, "prepare_labels", i, j)))
        rows.append(" ".join(vals) + " " if vals else "")
    return rows


def condlanenet_text(doc: Any, *, path: str = "<label>") -> str:
    """The ``.lines.txt`` text ``prepare_labels`` writes for a label document (a newline between lanes).

    >>> condlanenet_text({"Lines": [[{"x": "1.5", "y": 2}], []]})
    '1.5 2 \\n'
    """
    return "\n".join(_lane_rows(doc, path))


def condlanenet_lanes(doc: Any, *, path: str = "<label>") -> list[np.ndarray]:
    """The lanes ``parse_anno`` gives for a label document (float64 (N, 2), NaN possible, N >= 1 except for a
    lone odd value).

    Raises :class:`OriginalCrash` naming ``path`` where ``parse_anno`` raises (an empty lane that is not the last,
    a value ``float()`` refuses).

    >>> [l.tolist() for l in condlanenet_lanes({"Lines": [[{"x": "1.5", "y": 2}], []]})]
    [[[1.5, 2.0]]]
    >>> try:
    ...     condlanenet_lanes({"Lines": [[], [{"x": "1.5", "y": 2}]]}, path="a.lines.json")
    ... except LaneFormatError as exc:
    ...     print(exc)  # doctest: +ELLIPSIS
    a.lines.json: line 1 of the .lines.txt ...: parse_anno raises ValueError: could not convert string to float: '' ...
    """
    rows = _lane_rows(doc, path)
    if any("\n" in r or "\r" in r for r in rows):
        # a value holding a line break: read the text back as text-mode readlines() splits it
        rows = "\n".join(rows).replace("\r\n", "\n").replace("\r", "\n").split("\n")
    # readlines(): the empty text after the last newline is no line, so a last empty lane vanishes
    if rows and rows[-1] == "":
        rows.pop()
    lanes = []
    for k, row in enumerate(rows, start=1):
        tokens = row.strip().split(" ")
        try:
            vals = list(map(float, tokens))
        except ValueError as exc:
            hint = " (an empty lane that is not the last lane)" if not row.strip() else ""
            raise OriginalCrash(path, None, f"line {k} of the .lines.txt CondLaneNet writes for it: parse_anno raises "
                                f"ValueError: {exc}{hint}", original="ValueError",
                                kind="CondLaneNet's parse_anno crashes") from None
        n = len(vals) // 2
        lanes.append(np.array(vals[: 2 * n], dtype=np.float64).reshape(n, 2))
    return lanes


def ufld_lanes(doc: Any, *, path: str = "<label>") -> list[np.ndarray]:
    """The values ``read_label`` reads (``float(v)``), lane by lane, before scaling and sorting.

    Raises :class:`OriginalCrash` where ``float()`` raises, and ``LaneFormatError`` for NaN or infinity (which
    the C++ would read as the end of the lane; not reproduced).
    """
    lines = _lines_of(doc, path, "read_label")
    lanes = []
    for i, lane in enumerate(lines):
        if not isinstance(lane, (list, dict, str)):
            # a number, true/false or null is not iterable: read_label's loop over the lane raises TypeError
            raise OriginalCrash(path, None, f"lane {i} is a {type(lane).__name__}, not a list of points: "
                                "UFLDv2's read_label fails on it", original="TypeError",
                                kind="UFLDv2's read_label crashes") from None
        pts = np.empty((len(lane), 2), dtype=np.float64)
        for j, p in enumerate(lane):
            for k, key in enumerate(("x", "y")):
                v = _coord(p, key, path, "read_label", i, j)
                try:
                    pts[j, k] = float(v)
                except (ValueError, TypeError, OverflowError) as exc:  # OverflowError: float() of a huge JSON int
                    raise OriginalCrash(path, None, f"lane {i} point {j}: UFLDv2's read_label raises "
                                        f"{type(exc).__name__}: {exc}", original=type(exc).__name__,
                                        kind="UFLDv2's read_label crashes") from None
                if not math.isfinite(pts[j, k]):
                    raise LaneFormatError(path, None, f"lane {i} point {j}: {key} is {v!r}, not a finite number "
                                          "(the C++ would end the lane there; lanebench refuses it)",
                                          kind="not a finite number")
        lanes.append(pts)
    return lanes
