"""CULane scored as LaneATT's Python re-implementation ``utils/culane_metric.py`` scores it (lucastabelini/LaneATT).

Many published CULane numbers come from this script rather than from the official C++ (:mod:`.culane`).  It has
two IoU modes: ``official=True`` (a raster IoU, what LaneATT's ``lib/datasets/culane.py`` uses) is
``impl="laneatt"`` here; ``official=False`` (its CLI default, a shapely IoU) is ``impl="continuous"``
(:mod:`.culane_continuous`).  Everything else is shared and reproduced here:

* **list**: each line loses one leading ``/`` and its trailing whitespace, every ``.jpg`` becomes ``.lines.txt``,
  and the file is ``os.path.join(DIR, line)`` (:func:`lane_file_paths`);
* **lane files** (``load_culane_img_data``): ``readlines``, ``split()``, ``float`` per token (a token that is not a
  number raises ``ValueError``), then pairs by index (an odd count raises ``IndexError``), then lanes with fewer
  than 2 points (empty lines included) are **dropped**.  A missing file raises ``FileNotFoundError``.  All
  predictions are read before any annotation, so the first bad prediction file is the one reported;
* **interpolation** (``interp(lane, n=5)``): ``splprep([x, y], s=0, t=5, k=min(3, n - 1))`` (``t`` is ignored:
  FITPACK interpolation with u = normalised chord length) evaluated at ``(n - 1) * 5 + 1`` uniform u values;
  consecutive duplicate points make ``splprep`` fail with ``ValueError: Invalid inputs.``;
* **raster IoU** (``discrete_cross_iou``): ``draw_lane`` truncates the points with ``astype(np.int32)`` and draws
  ``cv2.line`` segment by segment, thickness 30, on a ``(590, 1640, 3)`` image; IoU = ``(x & y).sum() /
  (x | y).sum()`` (the three channels scale both sums alike, so one channel gives the same double);
* **matching**: ``linear_sum_assignment(1 - ious)`` on the (predictions x annotations) matrix, TP when IoU > t
  (strict); ``fp = #pred - tp``, ``fn = #anno - tp``; no prediction: ``fn = #anno``; no annotation: ``fp = #pred``;
* **totals**: ``P = TP / (TP + FP)``, ``R = TP / (TP + FN)``, ``F1 = 2PR / (P + R)``, all **0 when TP = 0** (never
  -1 or NaN, unlike the C++).

Where the original crashes, :class:`LaneATTMetricError` (a :class:`~lanebench.errors.LaneFormatError`) says which
input it cannot score and with which exception it fails (``original``).  Several IoU thresholds are scored in one
pass (the assignment does not depend on the threshold), and the work splits over processes (``workers``) without
changing the result.  Entry points: :func:`evaluate` (frames), :func:`evaluate_files` (one list),
:func:`evaluate_splits` (the nine category lists); the result is a :class:`Result`.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError, OfficialToolError
from lanebench.evaluation import summary_frame
from lanebench.evaluators.laneatt_metric import BitmapMask, F1Counts, interpolate_lane
from lanebench.frame import frames_by_path
from lanebench.parallel import run_chunked
from lanebench.scipy_compiled import linear_sum_assignment

__all__ = [
    "CATEGORIES",
    "IMPLS",
    "SPLIT_LISTS",
    "FrameScore",
    "LaneATTMetricError",
    "LaneMask",
    "Result",
    "evaluate",
    "evaluate_files",
    "evaluate_splits",
    "interpolate",
    "lane_file_paths",
    "raster_ious",
    "read_lane_file",
    "read_list",
    "score_image",
]

#: The implementations this module scores with: LaneATT's raster IoU and its shapely ("continuous") IoU.
IMPLS: tuple[str, ...] = ("laneatt", "continuous")
#: The nine CULane test categories (as :data:`lanebench.evaluators.culane.CATEGORIES`).
CATEGORIES: tuple[str, ...] = ("normal", "crowd", "hlight", "shadow", "noline", "arrow", "curve", "cross", "night")
SPLIT_LISTS: tuple[str, ...] = tuple(f"test{i}_{c}.txt" for i, c in enumerate(CATEGORIES))
TOTAL = "total"
SAMPLES_PER_SEGMENT = 5  # culane_metric: interp(lane, n=5)
DEFAULT_WIDTH = 30
DEFAULT_SIZE: tuple[int, int] = (590, 1640)
#: Images read, interpolated and scored together (bounds the memory on the 34,680-image test set).
BATCH = 64
_SCRIPT = "LaneATT's utils/culane_metric.py"
_TITLES = {"laneatt": "raster IoU, official=True", "continuous": "shapely IoU, official=False"}


class LaneATTMetricError(LaneFormatError):
    """Input on which LaneATT's ``utils/culane_metric.py`` crashes, so it has no number to reproduce.

    A :class:`~lanebench.errors.LaneFormatError` (file, 1-based line or None, reason) with ``original``: the
    exception the original raises there (``"IndexError"``, ``"FileNotFoundError"``, ``"ValueError"``, ...).

    >>> err = LaneATTMetricError("a.lines.txt", 2, "7 numbers: they do not pair up", original="IndexError")
    >>> str(err)
    "a.lines.txt:2: 7 numbers: they do not pair up (LaneATT's utils/culane_metric.py fails here with IndexError)"
    """

    def __init__(self, path: str, line: int | None, reason: str, *, original: str) -> None:
        self.original = original
        suffix = f" ({_SCRIPT} fails here with {original})"
        super().__init__(path, line, reason if reason.endswith(suffix) else reason + suffix)

    def __reduce__(self):  # keep every field across process boundaries (joblib workers)
        return (_rebuild_error, (self.path, self.line, self.reason, self.original))


def _rebuild_error(path: str, line: int | None, reason: str, original: str) -> LaneATTMetricError:
    return LaneATTMetricError(path, line, reason, original=original)


# ---------------------------------------------------------------------------------------------------------------
# reading, with the original's rules
# ---------------------------------------------------------------------------------------------------------------


def read_list(path: str | os.PathLike[str]) -> list[str]:
    """The lines of a list file as ``readlines()`` gives them (text mode: ``\\r\\n`` and ``\\r`` end lines too)."""
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.readlines()
    except OSError as exc:
        raise LaneATTMetricError(str(path), None, f"cannot read the list: {exc.strerror or exc}",
                                 original=type(exc).__name__) from None
    except UnicodeDecodeError as exc:
        raise LaneATTMetricError(str(path), None, f"the list is not UTF-8 text ({exc.reason})",
                                 original="UnicodeDecodeError") from None


def lane_file_paths(data_dir: str | os.PathLike[str], lines: Sequence[str]) -> list[str]:
    """``load_culane_data``'s file names: one leading ``/`` and the trailing whitespace go, every ``.jpg`` becomes
    ``.lines.txt``, then ``os.path.join(data_dir, ...)``.

    >>> lane_file_paths("pred", ["/driver_37_30frame/a.MP4/00060.jpg\\n", "b/c.jpg \\n"])
    ['pred/driver_37_30frame/a.MP4/00060.lines.txt', 'pred/b/c.lines.txt']
    """
    # LaneATT culane_metric.load_culane_data: line[1 if line[0] == '/' else 0:].rstrip().replace('.jpg', ...)
    return [os.path.join(os.fspath(data_dir), line[1 if line[:1] == "/" else 0:].rstrip().replace(".jpg", ".lines.txt"))
            for line in lines]


def _parse_lanes(text: str, path: str) -> tuple[list[np.ndarray], tuple[int, ...], int]:
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()  # readlines() makes no entry after the final newline
    # load_culane_img_data converts every token of every line first (ValueError), then pairs them (IndexError)
    values: list[list[float]] = []
    for n, line in enumerate(lines, 1):
        try:
            values.append([float(tok) for tok in line.split()])
        except ValueError as exc:
            raise LaneATTMetricError(path, n, f"a token is not a number: {exc}", original="ValueError") from None
    lanes, index = [], []
    for n, v in enumerate(values, 1):
        if len(v) % 2:
            raise LaneATTMetricError(path, n, f"{len(v)} numbers: the last x has no y (pairs are taken by index)",
                                     original="IndexError")
        if len(v) >= 4:  # lanes with fewer than 2 points are dropped
            lanes.append(np.array(v, dtype=np.float64).reshape(-1, 2))
            index.append(n - 1)
    return lanes, tuple(index), len(values) - len(lanes)


def read_lane_file(path: str | os.PathLike[str]) -> tuple[list[np.ndarray], tuple[int, ...], int]:
    """One ``.lines.txt`` as ``load_culane_img_data`` reads it.

    Returns
    -------
    lanes:
        float64 arrays of shape (N, 2), N >= 2, in file order.
    index:
        The 0-based line of each returned lane.
    dropped:
        Lines with fewer than 2 points (dropped, as the original drops them).

    A missing file, a token that is not a number or an odd number of values raise :class:`LaneATTMetricError`.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise LaneATTMetricError(path, None, f"cannot open the lane file: {exc.strerror or exc}",
                                 original=type(exc).__name__) from None
    except UnicodeDecodeError as exc:
        raise LaneATTMetricError(path, None, f"not UTF-8 text ({exc.reason})", original="UnicodeDecodeError") from None
    except ValueError as exc:  # open() of a name with a NUL byte (from the list)
        raise LaneATTMetricError(path.replace("\x00", "\\x00"), None, f"cannot open the lane file: {exc}",
                                 original="ValueError") from None
    return _parse_lanes(text, path)


# ---------------------------------------------------------------------------------------------------------------
# interpolation and the raster IoU
# ---------------------------------------------------------------------------------------------------------------


def interpolate(points: np.ndarray, *, path: str = "<lane>", line: int | None = None) -> np.ndarray:
    """``interp(points, n=5)``: the FITPACK interpolating spline evaluated at ``(N - 1) * 5 + 1`` uniform u.

    FITPACK's values are a few ulp off the straight line here, and ``draw_lane``'s truncation turns 3.999... into 3:

    >>> pts = interpolate(np.array([[0.0, 10.0], [10.0, 0.0]]))
    >>> pts[3].tolist(), pts.astype(np.int32).tolist()
    ([6.000000000000001, 3.999999999999999], [[0, 10], [2, 8], [4, 6], [6, 3], [8, 1], [10, 0]])
    """
    pts = np.asarray(points, dtype=np.float64)
    try:
        # LLAMAS's interpolate_lane is the same splprep(s=0, k=min(3, n-1)) + splev at linspace(0, 1, count); the
        # ignored t= argument (5 here, count there) changes nothing for task=0 (specs/evaluators.md)
        return interpolate_lane(pts, n=(len(pts) - 1) * SAMPLES_PER_SEGMENT + 1, path=path, line=line)
    except OfficialToolError as exc:
        reason = f"splprep cannot fit this lane of {len(pts)} points (consecutive duplicate points?)"
        raise LaneATTMetricError(path, line, reason, original=exc.original) from None


# draw_lane's masks are the LLAMAS evaluator's cropped bitmaps, drawn at this image size; the old public name stays
LaneMask = BitmapMask


def _int32(lane: np.ndarray) -> np.ndarray:
    """``lane.astype(np.int32)``: truncation toward zero (NaN and out-of-range values as numpy casts them)."""
    with np.errstate(invalid="ignore", over="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.ascontiguousarray(np.asarray(lane, dtype=np.float64).astype(np.int32))


def raster_ious(pred: Sequence[np.ndarray], gt: Sequence[np.ndarray], *, width: int = DEFAULT_WIDTH,
                image_size: tuple[int, int] = DEFAULT_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """``discrete_cross_iou``: the IoU of every interpolated prediction (rows) with every annotation (columns).

    Returns ``(ious, union)``: IoU = intersection / union pixel counts, and the union counts (a zero union makes the
    original's IoU NaN, which ``linear_sum_assignment`` then rejects; ``ious`` holds 0 there).
    """
    size = (int(image_size[0]), int(image_size[1]))
    pm = [BitmapMask(_int32(p), width, size) for p in pred]
    gm = [BitmapMask(_int32(g), width, size) for g in gt]
    inter = np.zeros((len(pm), len(gm)), dtype=np.int64)
    for i, a in enumerate(pm):
        for j, b in enumerate(gm):
            inter[i, j] = a.intersection(b)
    union = np.array([a.area for a in pm], dtype=np.int64)[:, None] + np.array([b.area for b in gm])[None, :] - inter
    ious = np.divide(inter, union, out=np.zeros(inter.shape), where=union > 0)
    return ious, union


# ---------------------------------------------------------------------------------------------------------------
# one image
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrameScore:
    """One image: the lanes scored and the assignment's pairs.

    ``gt_index`` / ``pred_index`` are the positions (file line - 1, or frame lane index) of the lanes that were
    scored (those with at least 2 points); ``matches`` are ``(gt position, pred position, IoU)`` for every pair of
    the assignment, whatever its IoU.  A pair is a TP at threshold t when its IoU > t.
    """

    image_path: str
    category: str | None
    gt_index: tuple[int, ...]
    pred_index: tuple[int, ...]
    matches: tuple[tuple[int, int, float], ...] = ()
    dropped_gt: int = 0
    dropped_pred: int = 0

    @property
    def num_gt(self) -> int:
        return len(self.gt_index)

    @property
    def num_pred(self) -> int:
        return len(self.pred_index)

    def tp_at(self, threshold: float) -> int:
        """True positives at one IoU threshold (IoU > threshold)."""
        return sum(1 for _, _, iou in self.matches if iou > threshold)

    def counts(self, threshold: float) -> F1Counts:
        tp = self.tp_at(threshold)
        return F1Counts(tp, self.num_pred - tp, self.num_gt - tp)

    def record(self, thresholds: Sequence[float], impl: str) -> dict[str, Any]:
        """A JSON-serialisable row: counts per threshold and the matches."""
        # the list entry without its trailing whitespace, as the script strips it (load_culane_data's rstrip)
        row: dict[str, Any] = {"image_path": self.image_path.rstrip(), "category": self.category, "impl": impl,
                               "gt_lanes": self.num_gt, "pred_lanes": self.num_pred}
        for t in thresholds:
            c = self.counts(t)
            key = f"{t:g}"
            row[f"tp@{key}"], row[f"fp@{key}"], row[f"fn@{key}"] = c.tp, c.fp, c.fn
        row["matches"] = [[g, p, iou] for g, p, iou in self.matches]
        if self.dropped_gt or self.dropped_pred:
            row["short_lanes_dropped"] = {"gt": self.dropped_gt, "pred": self.dropped_pred}
        return row


def _check_impl(impl: str) -> str:
    if impl not in IMPLS:
        raise ValueError(f"impl must be one of {', '.join(IMPLS)}, not {impl!r}")
    return impl


def _assign(ious: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return linear_sum_assignment(1 - ious)  # culane_metric: linear_sum_assignment(1 - ious), ious = pred x anno


def _interpolated(lanes: Sequence[np.ndarray], index: Sequence[int], path: str) -> list[np.ndarray]:
    return [interpolate(lane, path=path, line=i + 1) for lane, i in zip(lanes, index, strict=True)]


def _check_finite(interpolated: Sequence[np.ndarray], index: Sequence[int], path: str) -> None:
    """The shapely IoU's crash on a lane with a NaN or infinite coordinate, as an error naming its line.

    ``float()`` reads ``nan`` / ``inf``, splprep then gives NaN everywhere (a finite but huge value overflows the
    chord lengths to the same), and ``LineString(lane).buffer(...)`` hands it to GEOS, which kills the process
    (shapely 2 / GEOS 3.11+: a segfault).  The original has no number here, so this is one of its crashes.
    """
    for lane, i in zip(interpolated, index, strict=True):
        if not np.isfinite(lane).all():
            raise LaneATTMetricError(path, i + 1, "a NaN or infinite coordinate (or one so large that the spline "
                                     "overflows): shapely's buffer cannot take it", original="a GEOS crash")


def _iou_matrices(work: Sequence[tuple], impl: str, width: int, size: tuple[int, int]) -> list[tuple]:
    """Per image ``(ious, invalid)``: the IoU matrix and the pairs the original cannot divide, or
    ``(None, exception)`` when GEOS fails on the image (the original's shapely call fails there too)."""
    if impl != "continuous":
        out = []
        for _, ip, ig, _ in work:
            ious, union = raster_ious(ip, ig, width=width, image_size=size)
            out.append((ious, union == 0))
        return out
    import shapely

    from lanebench.evaluators.culane_continuous import continuous_ious_many

    try:
        return continuous_ious_many([(ip, ig) for _, ip, ig, _ in work], width=width, image_size=size)
    except shapely.errors.GEOSException:
        pass
    out = []  # some image's geometry makes GEOS fail: one by one, so that only that image fails
    for _, ip, ig, _ in work:
        try:
            out.extend(continuous_ious_many([(ip, ig)], width=width, image_size=size))
        except shapely.errors.GEOSException as exc:
            out.append((None, exc))
    return out


def score_image(gt: Sequence[np.ndarray], pred: Sequence[np.ndarray], *, impl: str = "laneatt",
                width: int = DEFAULT_WIDTH, image_size: tuple[int, int] = DEFAULT_SIZE, key: str = "<image>",
                category: str | None = None, gt_index: Sequence[int] | None = None,
                pred_index: Sequence[int] | None = None, gt_path: str | None = None,
                pred_path: str | None = None) -> FrameScore:
    """``culane_metric(pred, anno)`` for one image.

    ``gt`` and ``pred`` are lanes of at least 2 points (drop shorter ones first, as the loader does);
    ``gt_index`` / ``pred_index`` say where each lane came from (default: 0, 1, ...).  ``gt_path`` and
    ``pred_path`` name the files in errors (default: ``key``).

    >>> lane = np.array([[600.0 + 3 * k, 590.0 - 10 * k] for k in range(20)])
    >>> s = score_image([lane], [lane, lane + [400.0, 0.0]])
    >>> s.counts(0.5), s.matches[0][:2]
    (F1Counts(tp=1, fp=1, fn=0), (0, 0))
    """
    return _score_items([(gt, pred, gt_index, pred_index, key, gt_path, pred_path, category)], impl, width,
                        image_size)[0][1]


def _score_items(items: Sequence[tuple], impl: str, width: int, size: tuple[int, int]
                 ) -> list[tuple[LaneATTMetricError | None, FrameScore | None]]:
    """Score ``(gt, pred, gt_index, pred_index, key, gt_path, pred_path, category)`` items; per item either
    ``(None, score)`` or ``(error, None)`` with the error the original raises on that image.  Images are
    interpolated and scored :data:`BATCH` at a time (bounded memory; the shapely calls still see many lanes)."""
    _check_impl(impl)
    out: list[tuple[LaneATTMetricError | None, FrameScore | None]] = []
    for a in range(0, len(items), BATCH):
        out += _score_block(items[a:a + BATCH], impl, width, size)
    return out


def _score_block(items: Sequence[tuple], impl: str, width: int, size: tuple[int, int]
                 ) -> list[tuple[LaneATTMetricError | None, FrameScore | None]]:
    out: list[tuple[LaneATTMetricError | None, FrameScore | None]] = [(None, None)] * len(items)
    work = []  # (item number, interpolated preds, interpolated gts) of the images that need an IoU matrix
    for k, (gt, pred, gi, pi, key, gpath, ppath, cat) in enumerate(items):
        gi = tuple(range(len(gt))) if gi is None else tuple(gi)
        pi = tuple(range(len(pred))) if pi is None else tuple(pi)
        base = FrameScore(key, cat, gi, pi)
        if len(pred) == 0 or len(gt) == 0:  # culane_metric returns before interpolating
            out[k] = (None, base)
            continue
        try:  # interp of every prediction, then of every annotation
            ip = _interpolated(pred, pi, key if ppath is None else ppath)
            ig = _interpolated(gt, gi, key if gpath is None else gpath)
            if impl == "continuous":  # never hand a NaN / infinite coordinate to GEOS (issue 11.1)
                _check_finite(ip, pi, key if ppath is None else ppath)
                _check_finite(ig, gi, key if gpath is None else gpath)
        except LaneATTMetricError as exc:
            out[k] = (exc, None)
            continue
        work.append((k, ip, ig, base))
    for (k, _, _, base), (ious, invalid) in zip(work, _iou_matrices(work, impl, width, size), strict=True):
        where = items[k][6] or base.image_path
        if isinstance(invalid, Exception):
            out[k] = (LaneATTMetricError(where, None, f"GEOS cannot intersect these lanes: {invalid}",
                                         original=type(invalid).__name__), None)
            continue
        bad = np.argwhere(invalid)
        if len(bad):
            i, j = (int(v) for v in bad[0])
            if impl == "continuous":
                msg, original = "the IoU divides 0 by 0 (x.union(y).area is 0)", "ZeroDivisionError"
            else:
                msg, original = "IoU 0/0 is NaN, which linear_sum_assignment rejects", "ValueError"
            out[k] = (LaneATTMetricError(where, None, f"prediction lane "
                                         f"{base.pred_index[i] + 1} and annotation lane {base.gt_index[j] + 1} both "
                                         f"lie outside the image: {msg}", original=original), None)
            continue
        rows, cols = _assign(ious)
        matches = tuple((base.gt_index[c], base.pred_index[r], float(ious[r, c]))
                        for r, c in zip(rows.tolist(), cols.tolist(), strict=True))
        out[k] = (None, FrameScore(base.image_path, base.category, base.gt_index, base.pred_index, matches))
    return out


# ---------------------------------------------------------------------------------------------------------------
# the result
# ---------------------------------------------------------------------------------------------------------------


def _parse_thresholds(value: str | float | Sequence[float]) -> tuple[float, ...]:
    from lanebench.evaluators.culane import parse_iou_thresholds

    return parse_iou_thresholds(value)


@dataclass(frozen=True)
class Result:
    """CULane counts with LaneATT's rules, per group (``"total"`` and each category present) and IoU threshold.

    ``images`` holds the per-image :class:`FrameScore` items in input order; :meth:`merge` adds results over
    disjoint images.  ``params["impl"]`` says which implementation produced the numbers.
    """

    thresholds: tuple[float, ...]
    images: tuple[FrameScore, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "thresholds", tuple(float(t) for t in self.thresholds))
        object.__setattr__(self, "images", tuple(self.images))
        object.__setattr__(self, "params", dict(self.params))

    @property
    def impl(self) -> str:
        return str(self.params.get("impl", "laneatt"))

    @cached_property
    def groups(self) -> tuple[str, ...]:
        """``"total"``, then the categories present (in :data:`CATEGORIES` order, then others by name)."""
        cats = {im.category for im in self.images if im.category is not None}
        return (TOTAL, *[c for c in CATEGORIES if c in cats], *sorted(cats - set(CATEGORIES)))

    @cached_property
    def _table(self) -> dict[str, dict[float, F1Counts]]:
        """``{group: {threshold: F1Counts}}``, summed once over the images."""
        n, ths = len(self.images), np.array(self.thresholds)
        ious = [m[2] for im in self.images for m in im.matches]
        owner = np.repeat(np.arange(n), [len(im.matches) for im in self.images])
        tp = np.zeros((n, len(ths)), dtype=np.int64)
        np.add.at(tp, owner, (np.array(ious, dtype=np.float64).reshape(-1, 1) > ths).astype(np.int64))
        n_pred = np.array([im.num_pred for im in self.images], dtype=np.int64)
        n_gt = np.array([im.num_gt for im in self.images], dtype=np.int64)
        cats = np.array([im.category for im in self.images], dtype=object)
        table = {}
        for g in self.groups:
            sel = np.ones(n, dtype=bool) if g == TOTAL else cats == g
            t_sum, p_sum, g_sum = tp[sel].sum(axis=0), int(n_pred[sel].sum()), int(n_gt[sel].sum())
            table[g] = {t: F1Counts(int(v), p_sum - int(v), g_sum - int(v)) for t, v in zip(self.thresholds, t_sum,
                                                                                         strict=True)}
        return table

    @property
    def primary_threshold(self) -> float:
        return 0.5 if 0.5 in self.thresholds else self.thresholds[0]

    def _threshold(self, threshold: float | None) -> float:
        if threshold is None:
            return self.primary_threshold
        for t in self.thresholds:
            if math.isclose(t, threshold, rel_tol=0, abs_tol=1e-9):
                return t
        raise KeyError(f"no IoU threshold {threshold}; have: {', '.join(f'{t:g}' for t in self.thresholds)}")

    def get(self, group: str = TOTAL, threshold: float | None = None) -> F1Counts:
        """Counts of one group at one threshold (default: 0.5 if evaluated, else the first)."""
        t = self._threshold(threshold)
        if group not in self.groups:
            raise KeyError(f"no group {group!r}; have: {', '.join(self.groups)}")
        return self._table[group][t]

    counts = get

    def f1(self, group: str = TOTAL, threshold: float | None = None) -> float:
        return self.get(group, threshold).f1

    def mf1(self, group: str = TOTAL) -> float:
        """Mean F1 over the thresholds (F1 is 0, never NaN, without TP)."""
        return sum(self.get(group, t).f1 for t in self.thresholds) / len(self.thresholds)

    @property
    def dropped_lanes(self) -> dict[str, int]:
        """Lanes with fewer than 2 points the loader dropped, ground truth and predictions."""
        return {"gt": sum(im.dropped_gt for im in self.images), "pred": sum(im.dropped_pred for im in self.images)}

    def merge(self, other: Result) -> Result:
        """The result over the images of both (same thresholds and implementation required)."""
        if self.thresholds != other.thresholds or self.impl != other.impl:
            raise ValueError("cannot merge results of different IoU thresholds or implementations")
        return Result(self.thresholds, self.images + other.images, self.params)

    def official_text(self, list_name: str = "test.txt", threshold: float | None = None) -> str:
        """What the original prints for one list: ``TP: n`` ... ``F1: x.xxxx`` between ``=`` lines."""
        c = self.get(TOTAL, threshold)
        header = "=" * 20 + f" Results ({list_name})" + "=" * 20
        rows = [header]
        for name, value in (("TP", c.tp), ("FP", c.fp), ("FN", c.fn), ("Precision", c.precision),
                            ("Recall", c.recall), ("F1", c.f1)):
            rows.append(f"{name}: {value:.4f}" if isinstance(value, float) else f"{name}: {value}")
        rows.append("=" * len(header))
        return "\n".join(rows)

    # -- outputs ----------------------------------------------------------------------------------------------
    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per group and threshold: impl, TP, FP, FN, precision, recall, F1."""
        rows = []
        for g in self.groups:
            for t in self.thresholds:
                c = self.get(g, t)
                rows.append({"impl": self.impl, "category": g, "iou": t, "TP": c.tp, "FP": c.fp, "FN": c.fn,
                             "precision": c.precision, "recall": c.recall, "F1": c.f1})
        return rows

    def metrics(self) -> dict[str, Any]:
        """Every metric, the parameters and the thresholds (JSON-serialisable)."""
        groups = {g: {f"{t:g}": {"tp": c.tp, "fp": c.fp, "fn": c.fn, "precision": c.precision,
                                 "recall": c.recall, "f1": c.f1}
                      for t in self.thresholds for c in (self.get(g, t),)} for g in self.groups}
        out: dict[str, Any] = {"impl": self.impl, "params": dict(self.params), "thresholds": list(self.thresholds),
                               "groups": groups, "images": len(self.images), "short_lanes_dropped": self.dropped_lanes}
        if len(self.thresholds) > 1:
            out["mF1"] = {g: self.mf1(g) for g in self.groups}
        return out

    def per_frame_rows(self) -> list[dict[str, Any]]:
        """One row per image: ``image_path``, counts per threshold and the matches."""
        return [im.record(self.thresholds, self.impl) for im in self.images]

    def to_frame(self):
        """The summary rows as a :class:`pandas.DataFrame`."""
        return summary_frame(self)

    def format(self) -> str:
        """A readable table at the main threshold, F1 per threshold when there are several."""
        t0 = self.primary_threshold
        size = self.params.get("image_size", DEFAULT_SIZE)
        head = (f"CULane ({_SCRIPT}, {_TITLES.get(self.impl, self.impl)}): IoU > {t0:g}, lane width "
                f"{self.params.get('width', DEFAULT_WIDTH)}, {size[1]}x{size[0]}, {len(self.images)} images")
        lines = [head, f"{'category':<10} {'TP':>8} {'FP':>8} {'FN':>8} {'precision':>10} {'recall':>10} {'F1':>10}"]
        for g in self.groups:
            c = self.get(g, t0)
            lines.append(f"{g:<10} {c.tp:>8} {c.fp:>8} {c.fn:>8} {c.precision:>10.6f} {c.recall:>10.6f} "
                         f"{c.f1:>10.6f}")
        if len(self.thresholds) > 1:
            lines += ["", "F1 per IoU threshold (mF1 = mean over the thresholds)",
                      f"{'category':<10} " + " ".join(f"{t:>8g}" for t in self.thresholds) + f" {'mF1':>8}"]
            for g in self.groups:
                vals = " ".join(f"{self.get(g, t).f1:>8.6f}" for t in self.thresholds)
                lines.append(f"{g:<10} {vals} {self.mf1(g):>8.6f}")
        dropped = self.dropped_lanes
        if dropped["gt"] or dropped["pred"]:
            lines.append(f"lanes with fewer than 2 points (dropped, as the original drops them): "
                         f"{dropped['gt']} ground truth, {dropped['pred']} predicted")
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------------
# many images
# ---------------------------------------------------------------------------------------------------------------


def _check_params(width: int, image_size: Sequence[int]) -> tuple[int, tuple[int, int]]:
    if int(width) < 1:
        raise ValueError(f"width must be a positive number of pixels, got {width}")
    size = (int(image_size[0]), int(image_size[1]))
    if min(size) < 1:
        raise ValueError(f"image_size must be (H, W) with positive values, got {image_size!r}")
    return int(width), size


def _params(impl: str, thresholds: Sequence[float], width: int, size: tuple[int, int]) -> dict[str, Any]:
    return {"impl": impl, "iou_thresholds": list(thresholds), "width": width, "image_size": list(size)}


def _frame_chunk(items: Sequence[tuple], impl: str, width: int, size: tuple[int, int]) -> list:
    return _score_items(items, impl, width, size)


def _kept(lanes: Sequence[np.ndarray]) -> tuple[list[np.ndarray], tuple[int, ...], int]:
    idx = tuple(i for i, lane in enumerate(lanes) if len(lane) >= 2)
    return [np.asarray(lanes[i], dtype=np.float64) for i in idx], idx, len(lanes) - len(idx)


def evaluate(gt_frames: Iterable, pred_frames: Iterable, *, impl: str = "laneatt",
             iou_thresholds: str | float | Sequence[float] = (0.5,), width: int = DEFAULT_WIDTH,
             image_size: Sequence[int] = DEFAULT_SIZE, workers: int = 1) -> Result:
    """Score predicted frames against ground-truth frames as LaneATT's ``culane_metric.py`` does.

    Parameters
    ----------
    gt_frames:
        :class:`~lanebench.frame.Frame` objects, one per evaluated image; ``attrs["category"]`` groups them.
    pred_frames:
        Frames matched to the ground truth by ``image_path``.  Every ground-truth frame needs one: the original
        opens every prediction file, and a missing one raises :class:`LaneATTMetricError` (``FileNotFoundError``).
    impl:
        ``"laneatt"`` (raster IoU) or ``"continuous"`` (shapely IoU).
    iou_thresholds, width, image_size, workers:
        As :func:`lanebench.evaluators.culane.evaluate`.

    Examples
    --------
    >>> from lanebench.frame import Frame
    >>> lane = [(600.0 + 2 * k, 590.0 - 10 * k) for k in range(20)]
    >>> gt = [Frame("a.jpg", (590, 1640), [lane, [(5.0, 5.0)]], attrs={"category": "normal"})]
    >>> pred = [Frame("a.jpg", (590, 1640), [lane, [(100.0, 500.0), (120.0, 300.0)]])]
    >>> r = evaluate(gt, pred)
    >>> r.get("normal"), round(r.f1(), 6), r.dropped_lanes
    (F1Counts(tp=1, fp=1, fn=0), 0.666667, {'gt': 1, 'pred': 0})
    """
    impl = _check_impl(impl)
    thresholds = _parse_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    gts = list(gt_frames)
    preds = frames_by_path(pred_frames)
    for g in gts:  # the original loads every prediction before anything else
        if g.image_path not in preds:
            raise LaneATTMetricError(g.image_path, None, "no predicted frame for this image: the original opens "
                                     "every prediction file", original="FileNotFoundError")
    items, dropped = [], []
    for g in gts:
        gl, gi, gd = _kept(g.lanes)
        pl, pi, pd_ = _kept(preds[g.image_path].lanes)
        cat = g.attrs.get("category")
        items.append((gl, pl, gi, pi, g.image_path, None, None, None if cat is None else str(cat)))
        dropped.append((gd, pd_))
    scored = run_chunked(_frame_chunk, items, workers, impl, width, size)
    return Result(thresholds, _collect(scored, dropped), _params(impl, thresholds, width, size))


def _collect(scored: Sequence[tuple], dropped: Sequence[tuple[int, int]]) -> list[FrameScore]:
    images = []
    for (err, score), (gd, pd_) in zip(scored, dropped, strict=True):
        if err is not None:
            raise err
        images.append(FrameScore(score.image_path, score.category, score.gt_index, score.pred_index, score.matches,
                                 gd, pd_))
    return images


def _file_chunk(jobs: Sequence[tuple[str, str]], impl: str, width: int, size: tuple[int, int]) -> list:
    """Read and score ``(pred file, annotation file)`` pairs; per pair ``(phase, error or None, score, dropped)``
    with phase 0 (reading the prediction), 1 (reading the annotation) or 2 (scoring) for an error.  The phase,
    not the order of the work, decides which error is reported, so the pairs go :data:`BATCH` at a time."""
    return [r for a in range(0, len(jobs), BATCH) for r in _file_block(jobs[a:a + BATCH], impl, width, size)]


def _file_block(jobs: Sequence[tuple[str, str]], impl: str, width: int, size: tuple[int, int]) -> list:
    out: list = [None] * len(jobs)
    items, where = [], []
    for k, (pred_path, anno_path) in enumerate(jobs):
        try:
            pl, pi, pd_ = read_lane_file(pred_path)
        except LaneATTMetricError as exc:
            out[k] = (0, exc, None, None)
            continue
        try:
            gl, gi, gd = read_lane_file(anno_path)
        except LaneATTMetricError as exc:
            out[k] = (1, exc, None, None)
            continue
        items.append((gl, pl, gi, pi, "", anno_path, pred_path, None))
        where.append((k, (gd, pd_)))
    for (k, dropped), (err, score) in zip(where, _score_items(items, impl, width, size), strict=True):
        out[k] = (2, err, score, dropped)
    return out


_ListLines = "list[str] | LaneATTMetricError"


def _score_lists(groups: Sequence[tuple[str | None, str, _ListLines]], anno_dir: str, detect_dir: str, impl: str,
                 thresholds: tuple[float, ...], width: int, size: tuple[int, int], workers: int) -> Result:
    """Score several lists ``(category, list file, lines)``, each file pair once; raise what the original raises
    on the first list that fails (it runs the lists one after the other)."""
    jobs: dict[tuple[str, str], int] = {}
    plan = []
    for cat, list_file, lines in groups:
        if isinstance(lines, LaneATTMetricError):  # raised when the runs reach this list
            plan.append((cat, list_file, lines))
            continue
        preds, annos = lane_file_paths(detect_dir, lines), lane_file_paths(anno_dir, lines)
        entries = []
        for line, p, a in zip(lines, preds, annos, strict=True):
            key = (p, a)  # the names as opened (normalising 'x/../y' could hide a missing 'x')
            if key not in jobs:
                jobs[key] = len(jobs)
            entries.append((line.rstrip("\r\n"), jobs[key]))
        plan.append((cat, list_file, entries))
    pairs = list(jobs)
    done = run_chunked(_file_chunk, pairs, workers, impl, width, size)
    images = []
    for cat, _, entries in plan:
        if isinstance(entries, LaneATTMetricError):
            raise entries
        errors = [(done[k][0], pos, done[k][1]) for pos, (_, k) in enumerate(entries) if done[k][1] is not None]
        if errors:
            raise min(errors, key=lambda e: e[:2])[2]
        for entry, k in entries:
            _, _, s, (gd, pd_) = done[k]
            images.append(FrameScore(entry, cat, s.gt_index, s.pred_index, s.matches, gd, pd_))
    return Result(thresholds, images, _params(impl, thresholds, width, size))


def evaluate_files(anno_dir: str | os.PathLike, detect_dir: str | os.PathLike,
                   list_file: str | os.PathLike | None = None, *,
                   impl: str = "laneatt", iou_thresholds: str | float | Sequence[float] = (0.5,),
                   width: int = DEFAULT_WIDTH, image_size: Sequence[int] = DEFAULT_SIZE, workers: int = 1,
                   category: str | None = None) -> Result:
    """``eval_predictions(pred_dir, anno_dir, list)`` over the native files, for many thresholds at once.

    The files are named as :func:`lane_file_paths` says (``os.path.join``, so the directories need no trailing
    ``/``).  Errors come in the original's order: every prediction file is read first, then every annotation
    file, then the images are scored one by one.  ``category`` labels every image (``total`` is always there).
    """
    impl = _check_impl(impl)
    thresholds = _parse_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    if list_file is None:  # as the official scorer: GT/list/test.txt
        list_file = os.path.join(os.fspath(anno_dir), "list", "test.txt")
    lines = read_list(list_file)
    return _score_lists([(category, os.fspath(list_file), lines)], os.fspath(anno_dir), os.fspath(detect_dir),
                        impl, thresholds, width, size, workers)


def evaluate_splits(anno_dir: str | os.PathLike, detect_dir: str | os.PathLike, split_dir: str | os.PathLike, *,
                    impl: str = "laneatt", iou_thresholds: str | float | Sequence[float] = (0.5,),
                    width: int = DEFAULT_WIDTH, image_size: Sequence[int] = DEFAULT_SIZE, workers: int = 1) -> Result:
    """The nine category lists of ``split_dir`` (``--list test0_normal.txt ... test8_night.txt``).

    Each category is a group and ``total`` their sum.  The original runs the lists in turn, so the error of the
    first list that fails is raised.
    """
    impl = _check_impl(impl)
    thresholds = _parse_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    groups = []
    for cat, name in zip(CATEGORIES, SPLIT_LISTS, strict=True):
        path = os.path.join(os.fspath(split_dir), name)
        try:
            lines: list[str] | LaneATTMetricError = read_list(path)
        except LaneATTMetricError as exc:
            lines = exc
        groups.append((cat, path, lines))
    return _score_lists(groups, os.fspath(anno_dir), os.fspath(detect_dir), impl, thresholds, width, size, workers)
