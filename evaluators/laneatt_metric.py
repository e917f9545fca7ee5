"""The scorer pieces of LaneATT's ``utils/culane_metric.py`` that more than one evaluator uses.

The LLAMAS lane F1 (``unsupervised_llamas/culane_metric/evaluate.py``) is a copy of LaneATT's CULane metric, so
the LLAMAS evaluator (:mod:`.llamas_f1`) and LaneATT's CULane scorer (:mod:`.culane_laneatt`) share:

* :class:`F1Counts` -- TP / FP / FN with the script's ratio rules (``P = R = F1 = 0`` when ``TP = 0``);
* :func:`interpolate_lane` -- ``splprep(s=0, k=min(3, n - 1))`` + ``splev`` at ``n`` uniform parameters, through
  FITPACK directly (the same routines and arguments as scipy's wrappers);
* :class:`BitmapMask` / :func:`intersection_area` -- a lane drawn with ``cv2.line`` thickness ``width`` on a
  cropped canvas (re-exported from :mod:`.llamas_raster`, where the code stays while issue 12 rewrites it).

Where the script fails, these raise :class:`lanebench.errors.OfficialToolError`.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np

from lanebench.errors import OfficialToolError
from lanebench.evaluators.llamas_raster import BitmapMask, intersection_area
from lanebench.scipy_compiled import scipy_extension

__all__ = ["SPLINE_POINTS", "BitmapMask", "F1Counts", "intersection_area", "interpolate_lane",
           "interpolate_lane_quiet"]

SPLINE_POINTS = 50  # interpolate_lane(n=50)


@dataclass(frozen=True)
class F1Counts:
    """True positives, false positives and false negatives, with the official ratio rules.

    >>> c = F1Counts(63, 4, 21)
    >>> round(c.precision, 6), c.recall, round(c.f1, 6)
    (0.940299, 0.75, 0.834437)
    >>> F1Counts(0, 5, 5).f1
    0
    """

    tp: int
    fp: int
    fn: int

    def __add__(self, other: F1Counts) -> F1Counts:
        return F1Counts(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn)

    @property
    def precision(self) -> float:
        """``float(TP) / (TP + FP)``; ``0`` when ``TP == 0`` (as the original, an int then)."""
        return float(self.tp) / (self.tp + self.fp) if self.tp else 0

    @property
    def recall(self) -> float:
        """``float(TP) / (TP + FN)``; ``0`` when ``TP == 0``."""
        return float(self.tp) / (self.tp + self.fn) if self.tp else 0

    @property
    def f1(self) -> float:
        """``2 P R / (P + R)``; ``0`` when ``TP == 0``."""
        if not self.tp:
            return 0
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r)



try:  # FITPACK's parcur and splev without scipy's Python wrappers (same routines, same arguments; ~2x faster),
    # loaded without scipy.interpolate's __init__ (lanebench.scipy_compiled)
    _DFITPACK = scipy_extension("scipy.interpolate._dfitpack")
    _FITPACK = scipy_extension("scipy.interpolate._fitpack")
    _DFITPACK_INT = _DFITPACK.types.intvar.dtype  # scipy.interpolate._fitpack_impl.dfitpack_int
except (ImportError, AttributeError):  # pragma: no cover - another scipy layout: the public functions below
    _FITPACK = None


@functools.lru_cache(maxsize=8)
def _uniform(n: int) -> np.ndarray:
    """``np.linspace(0, 1, n)``, made once per ``n`` (read-only): the same array for every lane."""
    u = np.linspace(0.0, 1.0, n)
    u.flags.writeable = False
    return u


def _splprep_splev(pts: np.ndarray, k: int, n: int) -> np.ndarray:
    """``splev(linspace(0, 1, n), splprep([x, y], s=0, t=n, k=k)[0])`` through FITPACK directly.

    The arguments are those ``scipy.interpolate.splprep`` passes to ``_fitpack._parcur`` for ``s=0, task=0``
    (weights 1, ``nest = m + k + 1``, the ignored ``t`` included) and those ``splev`` passes to
    ``_dfitpack.splev``; ``tests/test_evaluator_llamas.py`` checks the result against the public functions.
    """
    if not 1 <= k <= 5:
        raise TypeError(f"1 <= k= {k} <=5 must hold")
    m = len(pts)
    nest = max(m + k + 1, 2 * k + 3)
    t, c, o = _FITPACK._parcur(np.ascontiguousarray(pts, dtype=np.float64).ravel(), np.ones(m), np.zeros(m), 0, 1,
                               k, 0, False, 0, np.atleast_1d(n), nest, np.array([], float),
                               np.array([], _DFITPACK_INT), 0)
    ier = o["ier"]
    if ier > 0 and ier not in (1, 2, 3):  # 1..3 only warn in splprep
        from scipy.interpolate._fitpack_impl import _iermess  # (splprep's messages; imports scipy.interpolate)

        message, error = _iermess.get(ier, _iermess["unknown"])
        raise error(message)
    c = c.reshape((2, len(t) - k - 1))
    u = _uniform(n)
    out = []
    for coef in c:
        y, ier = _DFITPACK.splev(t, coef, k, u, 0)
        if ier:
            raise ValueError("Invalid input data" if ier == 10 else "An error occurred")
        out.append(y)
    return np.array(out).T


def interpolate_lane(points: np.ndarray, *, n: int = SPLINE_POINTS, path: str = "<prediction>",
                     line: int | None = None) -> np.ndarray:
    """``interpolate_lane``: ``splprep(s=0, k=min(3, len - 1))`` through the points, ``splev`` at ``n`` uniform u.

    ``points`` are used as given (remove duplicates first, as the official version does).  Returns an array of
    shape ``(n, 2)``.  Where ``splprep`` fails the original fails too: :class:`OfficialToolError`.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # FITPACK warnings do not stop the original either
        return interpolate_lane_quiet(points, n=n, path=path, line=line)


def interpolate_lane_quiet(points: np.ndarray, *, n: int = SPLINE_POINTS, path: str = "<prediction>",
                           line: int | None = None) -> np.ndarray:
    """:func:`interpolate_lane` for a caller that already ignores warnings around many lanes (entering
    ``warnings.catch_warnings`` for each lane was ~10 % of fitting a LLAMAS prediction)."""
    pts = np.asarray(points, dtype=np.float64)
    k = min(3, len(pts) - 1)
    try:
        if _FITPACK is not None:
            return _splprep_splev(pts, k, n)
        from scipy.interpolate import splev, splprep

        tck, _ = splprep([pts[:, 0], pts[:, 1]], s=0, t=n, k=k)
    except (ValueError, TypeError) as exc:
        raise OfficialToolError(path, line, f"splprep cannot fit this lane ({len(pts)} points): {exc}",
                                original=type(exc).__name__) from None
    return np.array(splev(np.linspace(0.0, 1.0, n), tck)).T
