"""The checks of TuSimple's ``evaluate/lane.py`` on its input, with its messages, record by record.

``LaneEval.bench_one_submit`` rejects a submission with one of five messages (``MSG_*`` below); lanebench raises
them as :class:`OfficialCheckError` (a :class:`~lanebench.errors.LaneFormatError` that names the prediction file
and, where there is one, the line).  The per-record checks here run in lane.py's order, so the first bad line
gives the message lane.py would print:

1. a line that is not JSON (a trailing blank line included): ``MSG_LOAD``;
2. a different number of prediction and GT lines: ``MSG_COUNT`` (so a frame predicted twice while another is not
   is accepted, and counted twice);
3. ``raw_file``, ``lanes`` or ``run_time`` missing: ``MSG_KEYS``;
4. a ``raw_file`` not in the GT: ``MSG_UNKNOWN``;
5. anything ``LaneEval.bench`` raises on: ``MSG_FORMAT``.  In lane.py's order: a predicted lane whose length is not
   ``len(h_samples)`` (or that has no length); a ``run_time`` that Python cannot compare with 200 (a list,
   ``null``, a string: the Python 3 behaviour); and, only when the frame is actually scored (it has GT lanes and
   predictions and the (0, 0, 1) rule did not apply), a predicted x that is not a number.

What lane.py accepts is accepted: bools and floats as x (``true`` is 1), NaN (treated as missing, like any value
< 0), infinity (never within the threshold), integers of any size, a ``run_time`` that is NaN (never above 200),
``lanes`` given as an empty object or string (no lanes).

The ground truth is the benchmark's own file, on which lane.py does no checks: a malformed GT line (not JSON, a
missing key, a lane whose length differs from ``h_samples``, a value that is not a finite number) raises a
:class:`LaneFormatError` naming the GT file and line up front, where lane.py would crash or, for a lane of the
wrong length, print ``MSG_FORMAT`` once that frame is scored.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError

__all__ = [
    "MSG_COUNT",
    "MSG_FORMAT",
    "MSG_KEYS",
    "MSG_LOAD",
    "MSG_UNKNOWN",
    "OfficialCheckError",
    "gt_from_record",
    "prediction_lanes",
    "run_time_value",
]

MSG_LOAD = "Fail to load json file of the prediction."
MSG_COUNT = "We do not get the predictions of all the test tasks"
MSG_KEYS = "raw_file or lanes or run_time not in some predictions."
MSG_UNKNOWN = "Some raw_file from your predictions do not exist in the test tasks."
MSG_FORMAT = "Format of lanes error."


class OfficialCheckError(LaneFormatError):
    """A submission that the official ``lane.py`` rejects; ``message`` is lane.py's message, word for word.

    >>> e = OfficialCheckError("pred.json", 3, MSG_UNKNOWN, "clips/x/20.jpg")
    >>> e.message == MSG_UNKNOWN, str(e)
    (True, 'pred.json:3: Some raw_file from your predictions do not exist in the test tasks. [clips/x/20.jpg]')
    """

    def __init__(self, path: str, line: int | None, message: str, detail: str | None = None) -> None:
        self.message = message
        self.detail = detail
        super().__init__(path, line, f"{message} [{detail}]" if detail else message)

    def __reduce__(self):
        return (type(self), (self.path, self.line, self.message, self.detail))


def _as_float_matrix(values: list, width: int) -> np.ndarray | None:
    """A list of ``width``-long lists of numbers (bools, ints of any size, floats) as float64, else None."""
    if not values:
        return np.zeros((0, width))
    try:
        arr = np.array(values)
    except OverflowError:  # an int too large for a float next to floats: check element by element
        arr = np.array(values, dtype=object)
    except ValueError:  # ragged
        return None
    if arr.ndim == 2 and arr.shape[1] == width and arr.dtype.kind in "biuf":
        return arr.astype(np.float64, copy=False)
    if arr.dtype.kind != "O" or arr.ndim != 2 or arr.shape[1] != width:
        return None
    out = np.empty(arr.shape)
    for idx, v in np.ndenumerate(arr):  # huge ints land here; anything else that is not a number fails
        if type(v) not in (bool, int, float):
            return None
        try:
            out[idx] = float(v)
        except OverflowError:
            out[idx] = math.inf if v > 0 else -math.inf
    return out


def run_time_value(run_time: Any) -> float | None:
    """``run_time`` as a float for the ``> 200`` test, or None where Python 3 cannot compare it with 200.

    >>> run_time_value(True), run_time_value(10**400), run_time_value([10.0]), run_time_value(None)
    (1.0, inf, None, None)
    """
    if type(run_time) not in (bool, int, float):
        return None
    try:
        return float(run_time)
    except OverflowError:
        return math.inf if run_time > 0 else -math.inf


def prediction_lanes(lanes: Any, n_rows: int, n_gt: int, run_time: Any, max_run_time: float) -> np.ndarray | None:
    """The predicted lanes of one record as a float64 ``(P, n_rows)`` array, or None where ``bench`` raises.

    Checks run in ``LaneEval.bench``'s order (see the module docstring).  Where lane.py never looks at the x values
    (no GT lanes, no predictions, or the (0, 0, 1) rule), they are not checked and the array holds -2.

    >>> prediction_lanes([[1, 2], [3, 4]], 2, 2, 10.0, 200).tolist()
    [[1.0, 2.0], [3.0, 4.0]]
    >>> prediction_lanes([[1, 2, 3]], 2, 2, 10.0, 200) is None  # wrong length
    True
    >>> prediction_lanes([["a", "b"]], 2, 0, 10.0, 200).tolist()  # no GT lanes: lane.py never reads the values
    [[-2.0, -2.0]]
    """
    if isinstance(lanes, list):
        items = lanes
    elif isinstance(lanes, (dict, str)):  # lane.py iterates them: keys or characters
        items = list(lanes)
    else:
        return None
    for p in items:  # bench: any(len(p) != len(y_samples) for p in pred)
        if not isinstance(p, (list, str, dict)) or len(p) != n_rows:
            return None
    rt = run_time_value(run_time)  # bench: running_time > 200
    if rt is None:
        return None
    if rt > max_run_time or len(items) > n_gt + 2 or n_gt == 0 or not items:
        return np.full((len(items), n_rows), -2.0)
    if not all(isinstance(p, list) for p in items):
        return None
    return _as_float_matrix(items, n_rows)


def gt_from_record(rec: Any, *, path: str, line: int) -> tuple[str, np.ndarray, np.ndarray]:
    """One GT line as ``(raw_file, x of shape (G, H), h_samples of shape (H,))``; LaneFormatError if malformed.

    >>> raw, x, h = gt_from_record({"raw_file": "a.jpg", "lanes": [[-2, 5]], "h_samples": [240, 250]},
    ...                            path="gt.json", line=1)
    >>> raw, x.tolist(), h.tolist()
    ('a.jpg', [[-2.0, 5.0]], [240.0, 250.0])
    >>> gt_from_record({"raw_file": "a.jpg", "lanes": [[5]], "h_samples": [240, 250]}, path="gt.json", line=2)
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: gt.json:2: ground-truth lane 0 has 1 values but h_samples has 2
    """
    if not isinstance(rec, dict):
        raise LaneFormatError(path, line, f"ground-truth line is not a JSON object ({type(rec).__name__})")
    for key in ("raw_file", "lanes", "h_samples"):
        if key not in rec:
            raise LaneFormatError(path, line, f"ground-truth line lacks key {key!r}")
    raw_file, lanes, h_samples = rec["raw_file"], rec["lanes"], rec["h_samples"]
    if not isinstance(raw_file, str):
        raise LaneFormatError(path, line, f"ground-truth raw_file must be a string, got {raw_file!r}")
    h = _as_float_matrix([h_samples], len(h_samples)) if isinstance(h_samples, list) and h_samples else None
    if h is None or not np.isfinite(h).all():
        raise LaneFormatError(path, line, "ground-truth h_samples must be a non-empty list of finite numbers")
    if not isinstance(lanes, list):
        raise LaneFormatError(path, line, f"ground-truth lanes must be a list, got {type(lanes).__name__}")
    x = _as_float_matrix(lanes, h.shape[1])
    if x is None:
        for i, lane in enumerate(lanes):
            if not isinstance(lane, list):
                raise LaneFormatError(path, line, f"ground-truth lane {i} is not a list")
            if len(lane) != h.shape[1]:
                raise LaneFormatError(path, line, f"ground-truth lane {i} has {len(lane)} values but h_samples "
                                                  f"has {h.shape[1]}")
        raise LaneFormatError(path, line, "ground-truth lanes hold a value that is not a number")
    if not np.isfinite(x).all():
        i, j = (int(v) for v in np.argwhere(~np.isfinite(x))[0])
        raise LaneFormatError(path, line, f"ground-truth lane {i} value {j} is not a finite number")
    return raw_file, x, h[0]
