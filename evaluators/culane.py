"""CULane evaluation exactly as the official C++ tool (SCNN ``tools/lane_evaluation``) computes it.

Per image, every annotated lane is compared with every detected lane by the IoU of their rasterised masks: lanes
of more than two points are interpolated by the C++ natural cubic spline (:mod:`.culane_spline`), drawn 30 px wide
as OpenCV 4.6 ``cv::line`` draws them on a 1640 x 590 canvas (:mod:`.culane_raster`), lanes of fewer than two
points have similarity 0.  The pairs are matched by the C++'s own Kuhn-Munkres port (:mod:`.culane_km`), which
is threshold independent, and a matched pair is a true positive when its IoU is strictly above the threshold.
So many thresholds cost one pass: the IoU matrices and matches are computed once and TP is counted per
threshold.  ``fp = #det - tp`` and ``fn = #anno - tp`` per image; the counts are summed over the list.

Precision is ``tp / (tp + fp)`` or -1 when nothing was detected, recall ``tp / (tp + fn)`` or -1 when there is
no ground truth, F = ``2PR / (P + R)`` without a guard (``-nan`` when P = R = 0).  The nine test categories
(``list/test_split/test*_*.txt``, as ``Run.sh`` runs them) are evaluated separately and summed into the total as
``calTotal.m`` does.

Entry points:

* :func:`evaluate` - pure, over :class:`lanebench.frame.Frame` objects (matched by ``image_path``, categories from
  ``attrs["category"]``);
* :func:`evaluate_files` / :func:`evaluate_splits` - the native layout read with the C++'s own lenient rules
  (:mod:`.culane_io`): one list, or the nine category lists;
* the ``lanebench evaluate culane`` hook: :func:`add_arguments` and :func:`run_cli`.

All of them return a :class:`Result` (frozen) whose per-image :class:`FrameScore` items merge, so the work can be
split over processes (``workers=N`` uses joblib; the result does not depend on the worker count or the order of
the frames).  ``impl`` selects the scorer: ``"official"`` (this module, the default), ``"laneatt"`` or
``"continuous"`` (LaneATT's Python ``utils/culane_metric.py`` with its raster or shapely IoU, its own reading
rules and crashes: :mod:`.culane_laneatt`, imported only then); ``params["impl"]`` records it.
:mod:`.culane_compare` scores with all of them side by side (``--impl all``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError
from lanebench.evaluation import Evaluation, summary_frame
from lanebench.evaluators.culane_io import annotation_name, read_lane_files, read_list
from lanebench.evaluators.culane_km import km_match, km_matches
from lanebench.evaluators.culane_raster import (
    Rasteriser,
    RasterTable,
    block_iou_values,
    iou_matrices,
    iou_tuples,
    lane_vertices,
)
from lanebench.evaluators.culane_spline import interpolate_lanes, spline_vertices
from lanebench.frame import frames_by_path
from lanebench.parallel import run_chunked

__all__ = [
    "CATEGORIES",
    "IMPLS",
    "SPLIT_LISTS",
    "VERSION",
    "Counts",
    "FrameScore",
    "Result",
    "add_arguments",
    "evaluate",
    "evaluate_files",
    "evaluate_splits",
    "format_cpp",
    "raster_table",
    "parse_iou_thresholds",
    "run_cli",
    "score_lanes",
    "show_matches",
    "table_metrics",
    "result_metrics",
    "validation_metrics",
]

#: Bumped whenever a reported number could change.
VERSION = "1"
DATASET = "culane"
#: The nine CULane test categories, in the order of ``list/test_split`` (``test0_normal`` ... ``test8_night``).
CATEGORIES: tuple[str, ...] = ("normal", "crowd", "hlight", "shadow", "noline", "arrow", "curve", "cross", "night")
#: The category list files ``Run.sh`` evaluates.
SPLIT_LISTS: tuple[str, ...] = tuple(f"test{i}_{c}.txt" for i, c in enumerate(CATEGORIES))
TOTAL = "total"
DEFAULT_THRESHOLDS: tuple[float, ...] = (0.5,)
DEFAULT_SIZE: tuple[int, int] = (590, 1640)
DEFAULT_WIDTH = 30
#: The CULane scorers ``impl`` selects: the official C++ (this module), LaneATT's raster IoU, its shapely IoU.
IMPLS: tuple[str, ...] = ("official", "laneatt", "continuous")


# ---------------------------------------------------------------------------------------------------------------
# numbers and their printed form
# ---------------------------------------------------------------------------------------------------------------


def format_cpp(value: float) -> str:
    """A double as ``std::cout << value`` prints it (6 significant digits, ``%g``); NaN as glibc prints x86's
    default NaN (``-nan``, sign bit set).

    >>> [format_cpp(v) for v in (0.8258317025440313, 1.0, 0.0, -1.0, 0.90942028985, float("nan"), 1e-05)]
    ['0.825832', '1', '0', '-1', '0.90942', '-nan', '1e-05']
    """
    if math.isnan(value):
        return "-nan"
    return format(value, ".6g")


def parse_iou_thresholds(text: str | float | Sequence[float]) -> tuple[float, ...]:
    """IoU thresholds from ``0.5``, ``0.5,0.75`` or ``start:stop:step`` (stop included).

    Every value is the double nearest its decimal form, as the C++ ``atof("0.55")`` gives.

    >>> parse_iou_thresholds("0.5:0.95:0.05")
    (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95)
    >>> parse_iou_thresholds("0.5,0.75")
    (0.5, 0.75)
    >>> parse_iou_thresholds("0.3:0.1:0.1")
    Traceback (most recent call last):
    ...
    ValueError: IoU range 0.3:0.1:0.1 is empty
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        values = [float(text)]
    elif isinstance(text, str):
        values = []
        for part in text.split(","):
            part = part.strip()
            if not part:
                raise ValueError(f"empty IoU threshold in {text!r}")
            if ":" in part:
                bits = part.split(":")
                if len(bits) != 3:
                    raise ValueError(f"IoU range must be start:stop:step, got {part!r}")
                try:
                    start, stop, step = (Decimal(b) for b in bits)
                except InvalidOperation:
                    raise ValueError(f"not a number in IoU range {part!r}") from None
                if step <= 0:
                    raise ValueError(f"IoU range step must be positive, got {part!r}")
                n = int((stop - start) / step) if stop >= start else -1
                if n < 0:
                    raise ValueError(f"IoU range {part} is empty")
                values += [float(str(start + i * step)) for i in range(n + 1)]
            else:
                try:
                    values.append(float(Decimal(part)))
                except InvalidOperation:
                    raise ValueError(f"not a number: IoU threshold {part!r}") from None
    else:
        values = [float(v) for v in text]
    if not values:
        raise ValueError("no IoU threshold given")
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"IoU threshold must be finite, got {v}")
    return tuple(dict.fromkeys(values))


@dataclass(frozen=True)
class Counts:
    """TP / FP / FN summed over images, with the C++'s precision, recall and F.

    >>> c = Counts(211, 24, 65)
    >>> print(c.cpp_text())
    precision: 0.897872
    recall: 0.764493
    Fmeasure: 0.825832
    >>> Counts(0, 5, 5).f1, Counts(0, 0, 0).precision, Counts(0, 3, 0).recall
    (nan, -1.0, -1.0)
    """

    tp: int = 0
    fp: int = 0
    fn: int = 0

    def __add__(self, other: Counts) -> Counts:
        if not isinstance(other, Counts):
            return NotImplemented
        return Counts(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn)

    @property
    def precision(self) -> float:
        """``tp / (tp + fp)``; -1 when ``tp + fp == 0`` (C++ ``Counter::get_precision``)."""
        return -1.0 if self.tp + self.fp == 0 else self.tp / float(self.tp + self.fp)

    @property
    def recall(self) -> float:
        """``tp / (tp + fn)``; -1 when ``tp + fn == 0`` (C++ ``Counter::get_recall``)."""
        return -1.0 if self.tp + self.fn == 0 else self.tp / float(self.tp + self.fn)

    @property
    def f1(self) -> float:
        """``2 * P * R / (P + R)`` as ``evaluate.cpp`` computes it: NaN when P = R = 0, -1 when P = R = -1."""
        p, r = self.precision, self.recall
        num = 2 * p * r
        den = p + r
        if den == 0:
            return math.nan if num == 0 else math.copysign(math.inf, num)
        return num / den

    def cpp_text(self) -> str:
        """The three lines the C++ prints on stdout."""
        return (f"precision: {format_cpp(self.precision)}\nrecall: {format_cpp(self.recall)}\n"
                f"Fmeasure: {format_cpp(self.f1)}")

    def out_file_text(self, name: str = "OUT") -> str:
        """What the C++ writes to its ``-o`` file."""
        return (f"file: {name}\ntp: {self.tp} fp: {self.fp} fn: {self.fn}\nprecision: {format_cpp(self.precision)}"
                f"\nrecall: {format_cpp(self.recall)}\nFmeasure: {format_cpp(self.f1)}\n\n")

    def as_dict(self) -> dict[str, Any]:
        return {"tp": self.tp, "fp": self.fp, "fn": self.fn, "precision": self.precision, "recall": self.recall,
                "f1": self.f1, "precision_printed": format_cpp(self.precision),
                "recall_printed": format_cpp(self.recall), "f1_printed": format_cpp(self.f1)}


def _score(f: float) -> float:
    """An F for averaging: -nan (no TP) and the -1 of empty lists count as 0."""
    return f if math.isfinite(f) and f >= 0 else 0.0


# ---------------------------------------------------------------------------------------------------------------
# per-image results
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrameScore:
    """One image: the IoU matrix (annotations x detections), the KM match, and the category.

    ``match[i]`` is the detection matched to annotation ``i`` (or -1); it does not depend on the threshold.
    A pair counts as TP at threshold ``t`` when ``iou[i][match[i]] > t``.  ``gt_missing`` / ``pred_missing``:
    the annotation / detection file could not be opened (scored as no lanes, as the C++ does; set by the
    file-level runners only).
    """

    image_path: str
    category: str | None
    num_gt: int
    num_pred: int
    iou: tuple[tuple[float, ...], ...]
    match: tuple[int, ...]
    gt_missing: bool = False
    pred_missing: bool = False

    def tp_at(self, threshold: float) -> int:
        """True positives at one IoU threshold."""
        return sum(1 for i, j in enumerate(self.match) if j >= 0 and self.iou[i][j] > threshold)

    def counts(self, threshold: float) -> Counts:
        tp = self.tp_at(threshold)
        return Counts(tp, self.num_pred - tp, self.num_gt - tp)

    def record(self, thresholds: Sequence[float]) -> dict[str, Any]:
        """A JSON-serialisable row: counts per threshold, matches with their IoU, the IoU matrix (NaN -> None)."""
        row: dict[str, Any] = {"image_path": self.image_path, "gt_lanes": self.num_gt, "pred_lanes": self.num_pred,
                               "category": self.category}
        for t in thresholds:
            c = self.counts(t)
            key = _tkey(t)
            row[f"tp@{key}"], row[f"fp@{key}"], row[f"fn@{key}"] = c.tp, c.fp, c.fn
        row["gt_file_missing"], row["pred_file_missing"] = self.gt_missing, self.pred_missing
        row["matches"] = [[i, j, _json_float(self.iou[i][j])] for i, j in enumerate(self.match) if j >= 0]
        row["iou"] = [[_json_float(v) for v in r] for r in self.iou]
        return row


def _json_float(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _tkey(t: float) -> str:
    return f"{t:g}"


# ---------------------------------------------------------------------------------------------------------------
# the aggregated result
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Result:
    """CULane counts per group (``"total"`` and each category present) and per IoU threshold.

    ``counts[group][threshold]`` is a :class:`Counts`.  ``frames`` holds the per-image results (in input order);
    :meth:`merge` adds two results over disjoint images.  ``total`` is the sum over the images, which equals the
    sum over the categories (``calTotal.m``) when every image has one category.  :attr:`missing_annotations` /
    :attr:`missing_predictions` count the images (list entries) whose file could not be opened: the C++ scores
    them as images without lanes, and so do the counts here, but a folder named without its trailing ``/``
    makes every file missing, so they are reported.
    """

    thresholds: tuple[float, ...]
    counts: Mapping[str, Mapping[float, Counts]]
    frames: tuple[FrameScore, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_frames(cls, frames: Iterable[FrameScore], thresholds: Sequence[float],
                    params: Mapping[str, Any] | None = None) -> Result:
        """Sum per-image results into a result (groups: ``total`` and each category in :data:`CATEGORIES`
        order, then any other category by name)."""
        frames = tuple(frames)
        thresholds = tuple(thresholds)
        cats = {f.category for f in frames if f.category is not None}
        order = [c for c in CATEGORIES if c in cats] + sorted(cats - set(CATEGORIES))
        # matched IoUs of every frame, then TP per frame and threshold in one go (NaN is never above)
        vals, owner = [], []
        for k, f in enumerate(frames):
            for i, j in enumerate(f.match):
                if j >= 0:
                    vals.append(f.iou[i][j])
                    owner.append(k)
        n = len(frames)
        v = np.asarray(vals, dtype=np.float64)
        o = np.asarray(owner, dtype=np.int64)
        tp = np.stack([np.bincount(o, weights=v > t, minlength=n) for t in thresholds]) if n else \
            np.zeros((len(thresholds), 0))
        n_gt = np.array([f.num_gt for f in frames], dtype=np.int64)
        n_pred = np.array([f.num_pred for f in frames], dtype=np.int64)
        cat_of = {c: i for i, c in enumerate(order)}
        gid = np.array([cat_of.get(f.category, -1) if f.category is not None else -1 for f in frames],
                       dtype=np.int64)
        groups: dict[str, list[Counts]] = {}
        for name, sel in [(TOTAL, np.ones(n, dtype=bool))] + [(c, gid == i) for i, c in enumerate(order)]:
            t_sum = tp[:, sel].sum(axis=1).round().astype(np.int64)
            g_sum, p_sum = int(n_gt[sel].sum()), int(n_pred[sel].sum())
            groups[name] = [Counts(int(x), p_sum - int(x), g_sum - int(x)) for x in t_sum]
        counts = {g: dict(zip(thresholds, v, strict=True)) for g, v in groups.items()}
        return cls(thresholds, counts, frames, dict(params or {}))

    def merge(self, other: Result) -> Result:
        """The result over both sets of images (same thresholds needed)."""
        if self.thresholds != other.thresholds:
            raise ValueError(f"cannot merge results over different IoU thresholds: {self.thresholds} and "
                             f"{other.thresholds}")
        return Result.from_frames(self.frames + other.frames, self.thresholds, self.params)

    @property
    def protocol(self) -> Any:
        """How these numbers were computed (:class:`lanebench.protocol.Protocol`): scorer, lane width, canvas,
        thresholds; the list is filled in by ``lanebench evaluate`` from its inputs."""
        from lanebench.protocol import Protocol

        p = self.params
        return Protocol("culane", scorer=str(p.get("impl", "official")), scorer_version=VERSION,
                        lane_width=p.get("width", DEFAULT_WIDTH), image_size=tuple(p.get("image_size", DEFAULT_SIZE)),
                        iou_thresholds=self.thresholds)

    @property
    def missing_annotations(self) -> int:
        """Images whose annotation file could not be opened (counted as no lanes, as the C++ does)."""
        return sum(1 for f in self.frames if f.gt_missing)

    @property
    def missing_predictions(self) -> int:
        """Images whose detection file could not be opened (counted as no detections, as the C++ does)."""
        return sum(1 for f in self.frames if f.pred_missing)

    def missing_note(self) -> str:
        """One line on the missing files ('' when none): the numbers count them as images without lanes."""
        parts = [f"{n} of {len(self.frames)} {what} files" for n, what in
                 ((self.missing_annotations, "annotation"), (self.missing_predictions, "prediction")) if n]
        if not parts:
            return ""
        return (f"note: {' and '.join(parts)} could not be opened; counted as images without lanes, as the "
                f"official tool does")

    # -- lookups ----------------------------------------------------------------------------------------------
    def get(self, group: str = TOTAL, threshold: float = 0.5) -> Counts:
        """Counts of one group at one threshold (``KeyError`` naming what exists otherwise)."""
        if group not in self.counts:
            raise KeyError(f"no group {group!r}; have: {', '.join(self.counts)}")
        by_t = self.counts[group]
        if threshold not in by_t:
            raise KeyError(f"no IoU threshold {threshold}; have: {', '.join(map(_tkey, self.thresholds))}")
        return by_t[threshold]

    def f1(self, group: str = TOTAL, threshold: float = 0.5) -> float:
        """The C++ F of one group at one threshold (NaN when there is no TP but something to count)."""
        return self.get(group, threshold).f1

    def mf1(self, group: str = TOTAL) -> float:
        """Mean F1 over the thresholds (as CLRNet-style papers report mF1 over 0.50:0.95:0.05); an F without
        any TP (-nan) counts as 0."""
        return sum(_score(self.counts[group][t].f1) for t in self.thresholds) / len(self.thresholds)

    @property
    def primary_threshold(self) -> float:
        return 0.5 if 0.5 in self.thresholds else self.thresholds[0]

    # -- outputs ----------------------------------------------------------------------------------------------
    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per group and threshold: TP, FP, FN, precision, recall, F1 (and the C++ strings)."""
        rows = []
        for g, by_t in self.counts.items():
            for t in self.thresholds:
                c = by_t[t]
                rows.append({"category": g, "iou": t, "TP": c.tp, "FP": c.fp, "FN": c.fn,
                             "precision": c.precision, "recall": c.recall, "F1": c.f1,
                             "F1_printed": format_cpp(c.f1)})
        return rows

    def metrics(self) -> dict[str, Any]:
        """Every metric, the parameters and the thresholds (JSON-serialisable except NaN, which callers map)."""
        groups = {g: {_tkey(t): by_t[t].as_dict() for t in self.thresholds} for g, by_t in self.counts.items()}
        out: dict[str, Any] = {"params": dict(self.params), "thresholds": list(self.thresholds), "groups": groups,
                               "images": len(self.frames), "missing_annotations": self.missing_annotations,
                               "missing_predictions": self.missing_predictions}
        if len(self.thresholds) > 1:
            out["mF1"] = {g: self.mf1(g) for g in self.counts}
        for t in (0.5, 0.75):
            if t in self.thresholds:
                out[f"F1@{int(round(t * 100))}"] = {g: self.counts[g][t].f1 for g in self.counts}
        return out

    def per_frame_rows(self) -> list[dict[str, Any]]:
        """One row per image: ``image_path``, counts per threshold, matches and IoU matrix."""
        return [f.record(self.thresholds) for f in self.frames]

    def to_frame(self):
        """The summary rows as a :class:`pandas.DataFrame`."""
        return summary_frame(self)

    def official_text(self, threshold: float | None = None) -> str:
        """What the C++ prints for the ``total`` group at ``threshold`` (default: the main one)."""
        return self.get(TOTAL, self.primary_threshold if threshold is None else threshold).cpp_text()

    def format(self) -> str:
        """A readable table: counts and the C++'s numbers at the main threshold, F1 per threshold if several."""
        t0 = self.primary_threshold
        p = self.params
        head = (f"CULane (official C++ semantics): IoU > {_tkey(t0)}, lane width {p.get('width', DEFAULT_WIDTH)}, "
                f"{_size_text(p.get('image_size', DEFAULT_SIZE))}, {len(self.frames)} images")
        lines = [head, f"{'category':<10} {'TP':>8} {'FP':>8} {'FN':>8} {'precision':>10} {'recall':>10} "
                       f"{'F1':>10}"]
        for g, by_t in self.counts.items():
            c = by_t[t0]
            lines.append(f"{g:<10} {c.tp:>8} {c.fp:>8} {c.fn:>8} {format_cpp(c.precision):>10} "
                         f"{format_cpp(c.recall):>10} {format_cpp(c.f1):>10}")
        if len(self.thresholds) > 1:
            lines.append("")
            lines.append("F1 per IoU threshold" + (" (mF1 = mean over the thresholds, -nan counted as 0)"))
            cols = [_tkey(t) for t in self.thresholds]
            lines.append(f"{'category':<10} " + " ".join(f"{c:>8}" for c in cols) + f" {'mF1':>8}")
            for g, by_t in self.counts.items():
                vals = " ".join(f"{format_cpp(by_t[t].f1):>8}" for t in self.thresholds)
                lines.append(f"{g:<10} {vals} {format_cpp(self.mf1(g)):>8}")
        note = self.missing_note()
        if note:
            lines.append(note)
        return "\n".join(lines)


def _size_text(size: Sequence[int]) -> str:
    return f"{size[1]}x{size[0]}"


# ---------------------------------------------------------------------------------------------------------------
# scoring
# ---------------------------------------------------------------------------------------------------------------


def _groups(lanes: Sequence[np.ndarray], batch: int = 64, max_samples: int = 400_000) -> list[list[int]]:
    """The lanes to draw (at least 2 points; the others have similarity 0) in batches of at most ``batch`` lanes
    and about ``max_samples`` spline samples."""
    sizes = np.fromiter((len(lane) for lane in lanes), np.int64, len(lanes))
    drawn = np.flatnonzero(sizes >= 2)
    if len(drawn) <= batch and 50 * int(sizes[drawn].sum()) <= max_samples:
        return [drawn.tolist()] if len(drawn) else []  # (the usual case: one batch, without the loop below)
    groups: list[list[int]] = []
    size = 0
    for i, lane in enumerate(lanes):
        if len(lane) < 2:
            continue
        n = 50 * len(lane)
        if not groups or len(groups[-1]) >= batch or size + n > max_samples:
            groups.append([])
            size = 0
        groups[-1].append(i)
        size += n
    return groups


def _f32(lanes: Sequence[np.ndarray]) -> list[np.ndarray]:
    # The C++ stores the doubles it read in Point2f: a value beyond float32's range (|v| > 3.4e38) becomes
    # +-inf there too; numpy's "overflow encountered in cast" RuntimeWarning for it is noise (issue 11.13).
    with np.errstate(over="ignore"):
        return [np.asarray(lane, dtype=np.float64).astype(np.float32) for lane in lanes]


def _rasters(lanes: Sequence[np.ndarray], ras: Rasteriser) -> list:
    """Rasters of lanes (None for a lane with fewer than 2 points: similarity 0)."""
    out: list = [None] * len(lanes)
    for idx in _groups(lanes):
        pts, offsets = interpolate_lanes(_f32([lanes[i] for i in idx]))
        verts, voff = lane_vertices(pts, offsets)
        for i, r in zip(idx, ras.draw_batch(verts, voff, deduplicated=True), strict=True):
            out[i] = r
    return out


def raster_table(lanes: Sequence[np.ndarray], ras: Rasteriser, *, dedupe: bool = False
                 ) -> tuple[RasterTable, np.ndarray]:
    """The masks the C++ draws for ``lanes`` (spline, ``cvRound``, ``cv::line``; a lane of fewer than 2 points has
    none) as one :class:`~lanebench.evaluators.culane_raster.RasterTable`, and each lane's row in it (-1: no
    mask), with the numba kernels of ``ras``, as :func:`~lanebench.evaluators.culane_raster.block_iou_values`
    scores them.  ``dedupe``: a lane listed twice (a detection copying its annotation, as many OpenLane results
    do) is drawn once and shares its row (the same mask: the drawing is deterministic)."""
    keep: list[int] | None = None
    if dedupe:
        first: dict[tuple, int] = {}
        arrays = [np.asarray(lane) for lane in lanes]
        alias = np.fromiter((first.setdefault((a.dtype.str, a.shape, a.tobytes()), i)
                             for i, a in enumerate(arrays)), np.int64, len(arrays))
        keep = list(first.values())
    uniq = lanes if keep is None else [lanes[i] for i in keep]
    row_u = np.full(len(uniq), -1, np.int64)
    tables = []
    n = 0
    for idx in _groups(uniq, batch=1 << 30, max_samples=2_000_000):
        verts, voff, flags = spline_vertices([uniq[i] for i in idx], ras.size)  # (float32 there)
        tables.append(ras.draw_table(verts, voff, flags))
        row_u[idx] = np.arange(n, n + len(idx))
        n += len(idx)
    if not tables:
        tables.append(RasterTable.from_rasters([]))
    table = RasterTable.concat(tables)
    if keep is None:
        return table, row_u
    where = np.zeros(len(lanes), np.int64)
    where[keep] = np.arange(len(keep))
    return table, row_u[where[alias]]


def _match(iou: Sequence[Sequence[float]], n_gt: int, n_pred: int
           ) -> tuple[tuple[tuple[float, ...], ...], tuple[int, ...]]:
    if n_gt == 0 or n_pred == 0:
        return tuple(tuple(0.0 for _ in range(n_pred)) for _ in range(n_gt)), (-1,) * n_gt
    iou = tuple(tuple(row) for row in iou)
    return iou, tuple(km_match(iou))


def score_lanes(gt_lanes: Sequence[np.ndarray], pred_lanes: Sequence[np.ndarray], ras: Rasteriser,
                ) -> tuple[tuple[tuple[float, ...], ...], tuple[int, ...]]:
    """The C++ ``Counter::count_im_pair`` up to the threshold: IoU matrix and KM match for one image.

    Parameters
    ----------
    gt_lanes, pred_lanes:
        float arrays of shape (N, 2) (rounded to float32 as ``Point2f``); N may be 0 or 1 (similarity 0).
    ras:
        The :class:`~lanebench.evaluators.culane_raster.Rasteriser` of the evaluation size and lane width.

    Returns
    -------
    ``(iou, match)``: ``iou[i][j]`` for annotation i and detection j, ``match[i]`` the detection matched to i or -1.
    """
    return _score_many([(gt_lanes, pred_lanes)], ras)[0]


_GROUP = 32  # images whose lanes are drawn together (bounded memory, long enough batches)


def _score_many(items: Sequence[tuple[Sequence[np.ndarray], Sequence[np.ndarray]]], ras: Rasteriser):
    """:func:`score_lanes` for many images, drawing the lanes of :data:`_GROUP` images at a time."""
    if len(items) > _GROUP:
        return [r for a in range(0, len(items), _GROUP) for r in _score_many(items[a : a + _GROUP], ras)]
    lanes: list[np.ndarray] = []
    spans = []
    for g, p in items:
        if len(g) == 0 or len(p) == 0:
            spans.append(None)  # nothing is drawn for an image without annotations or detections
            continue
        a = len(lanes)
        lanes.extend(g)
        b = len(lanes)
        lanes.extend(p)
        spans.append((a, b, len(lanes)))
    present = [sp for sp in spans if sp is not None]
    if ras.compiled:
        # the kernels' spans scored where they lie, without a LaneRaster per lane; the matching of all images in
        # one kernel call
        table, row = raster_table(lanes, ras)
        values, shapes = block_iou_values(table, [(row[a:b], row[b:c]) for a, b, c in present])
        ious = iter(zip(iou_tuples(values, shapes), map(tuple, km_matches(values, shapes)), strict=True))
        return [next(ious) if sp is not None else _match((), len(g), len(p))
                for (g, p), sp in zip(items, spans, strict=True)]
    rasters = _rasters(lanes, ras)
    ious = iter(iou_matrices([(rasters[a:b], rasters[b:c]) for a, b, c in present]))
    return [_match(next(ious) if sp is not None else (), len(g), len(p))
            for (g, p), sp in zip(items, spans, strict=True)]


def _score_batch(items: Sequence[tuple[Sequence[np.ndarray], Sequence[np.ndarray]]], width: int,
                 size: tuple[int, int]) -> list[tuple[tuple[tuple[float, ...], ...], tuple[int, ...]]]:
    return _score_many(items, Rasteriser(size, width))


def _score_file_batch(pairs: Sequence[tuple[str, str]], width: int, size: tuple[int, int]):
    ras = Rasteriser(size, width)
    out = []
    for a in range(0, len(pairs), _GROUP):
        chunk = pairs[a : a + _GROUP]
        files = read_lane_files([name for pair in chunk for name in pair])
        read = list(zip(files[0::2], files[1::2], strict=True))
        # evaluate.cpp read_lane_file: a file that cannot be opened is an image without lanes (silently)
        items = [(g or [], p or []) for g, p in read]
        scored = _score_many(items, ras)
        out += [(len(g), len(p), iou, match, rg is None, rp is None)
                for (g, p), (rg, rp), (iou, match) in zip(items, read, scored, strict=True)]
    return out


def _check_params(width: int, image_size: Sequence[int]) -> tuple[int, tuple[int, int]]:
    if int(width) < 1:
        raise ValueError("width_lane must be positive")  # the C++ message (evaluate.cpp)
    if int(width) < 2:
        raise ValueError("lane width 1 (thin-line drawing) is not supported; the CULane protocol uses 30")
    size = (int(image_size[0]), int(image_size[1]))
    if min(size) < 1:
        raise ValueError(f"image_size must be (H, W) with positive values, got {image_size!r}")
    return int(width), size


def _params(thresholds, width, size) -> dict[str, Any]:
    return {"impl": "official", "iou_thresholds": list(thresholds), "width": width, "image_size": list(size)}


#: ``impl`` -> the module that scores it (None: this one).  The others are imported only when asked for (they need
#: cv2 and shapely); they provide ``evaluate``, ``evaluate_files`` and ``evaluate_splits`` with the same parameters.
IMPL_MODULES: Mapping[str, str | None] = {"official": None, "laneatt": "lanebench.evaluators.culane_laneatt",
                                          "continuous": "lanebench.evaluators.culane_laneatt"}


def _hands_over(function: Any) -> Any:
    """Run ``function`` (an entry point with an ``impl`` keyword) in the module :data:`IMPL_MODULES` names for
    ``impl``, passing ``impl`` on; ``impl="official"`` runs it here."""
    import functools
    import importlib

    @functools.wraps(function)
    def entry(*args: Any, impl: str = "official", **kwargs: Any) -> Any:
        if impl not in IMPL_MODULES:
            raise ValueError(f"impl must be one of {', '.join(IMPLS)}, not {impl!r}")
        module = IMPL_MODULES[impl]
        if module is None:
            return function(*args, **kwargs)
        return getattr(importlib.import_module(module), function.__name__)(*args, impl=impl, **kwargs)

    return entry


@_hands_over
def evaluate(gt_frames: Iterable, pred_frames: Iterable, *, iou_thresholds: str | float | Sequence[float] = (0.5,),
             width: int = DEFAULT_WIDTH, image_size: Sequence[int] = DEFAULT_SIZE, workers: int = 1) -> Result:
    """Score predicted frames against ground-truth frames as the CULane C++ evaluator does.

    Parameters
    ----------
    gt_frames:
        :class:`~lanebench.frame.Frame` objects, one per evaluated image (a repeated image counts twice, as a
        repeated list entry does in the C++); ``attrs["category"]`` groups them.
    pred_frames:
        Frames matched to the ground truth by ``image_path``; an image without a predicted frame has no
        detections (the C++'s missing file); predicted frames of other images are ignored.
    iou_thresholds:
        One or more thresholds (``0.5``, ``"0.5,0.75"``, ``"0.5:0.95:0.05"``); TP when IoU > threshold.
    width:
        Lane width in pixels (``-w``).
    image_size:
        ``(H, W)`` of the drawing canvas (``-r``, ``-c``); every lane is drawn on it whatever the frame's size.
    workers:
        Processes for the per-image work (joblib); the result does not depend on it.
    impl:
        ``"official"`` (the C++), or ``"laneatt"`` / ``"continuous"``: LaneATT's Python metric, which returns a
        :class:`lanebench.evaluators.culane_laneatt.Result` (see that module).

    Returns
    -------
    Result

    Examples
    --------
    >>> from lanebench.frame import Frame
    >>> lane = [(600.0 + 2 * k, 590.0 - 10 * k) for k in range(20)]
    >>> gt = [Frame("a.jpg", (590, 1640), [lane], attrs={"category": "normal"})]
    >>> pred = [Frame("a.jpg", (590, 1640), [lane, [(100.0, 500.0), (120.0, 300.0)]])]
    >>> r = evaluate(gt, pred)
    >>> c = r.get("normal", 0.5)
    >>> (c.tp, c.fp, c.fn), format_cpp(c.f1)
    ((1, 1, 0), '0.666667')
    """
    thresholds = parse_iou_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    gts = list(gt_frames)
    preds = frames_by_path(pred_frames)
    items = []
    for g in gts:
        p = preds.get(g.image_path)
        items.append((list(g.lanes), list(p.lanes) if p is not None else []))
    scored = run_chunked(_score_batch, items, workers, width, size)
    frames = []
    for g, (gl, pl), (iou, match) in zip(gts, items, scored, strict=True):
        cat = g.attrs.get("category")
        frames.append(FrameScore(g.image_path, None if cat is None else str(cat), len(gl), len(pl), iou, match))
    return Result.from_frames(frames, thresholds, _params(thresholds, width, size))


def _pairs_for_list(anno_dir: str, detect_dir: str, entries: Sequence[str]) -> list[tuple[str, str]]:
    out = []
    for e in entries:
        name = annotation_name(e)
        out.append((str(anno_dir) + name, str(detect_dir) + name))
    return out


def _read_list_checked(list_file: str) -> list[str]:
    try:
        return read_list(str(list_file))
    except OSError:
        # evaluate.cpp: "Error: file <list> not exist!" and exit code 1
        raise LaneFormatError(str(list_file), None, f"Error: file {list_file} not exist!") from None


def _norm_key(path: str) -> str:
    """Collapse repeated slashes: the same file named twice is read and scored once."""
    while "//" in path:
        path = path.replace("//", "/")
    return path


def _score_entries(groups: Sequence[tuple[str | None, list[str]]], anno_dir: str, detect_dir: str,
                   thresholds: tuple[float, ...], width: int, size: tuple[int, int], workers: int) -> Result:
    """Score the entries of several lists (category, entries) once per distinct file pair."""
    jobs: dict[tuple[str, str], int] = {}
    plan = []
    for cat, entries in groups:
        for e, (a, d) in zip(entries, _pairs_for_list(anno_dir, detect_dir, entries), strict=True):
            key = (_norm_key(a), _norm_key(d))
            if key not in jobs:
                jobs[key] = len(jobs)
            plan.append((e, cat, jobs[key]))
    pairs = list(jobs)
    scored = run_chunked(_score_file_batch, pairs, workers, width, size)
    frames = []
    for entry, cat, k in plan:
        n_gt, n_pred, iou, match, gt_missing, pred_missing = scored[k]
        # the per-frame image path is the entry without the line's trailing whitespace (CULane's lists have a
        # trailing space on some lines; the C++ keeps it in the file name it builds, which annotation_name drops)
        frames.append(FrameScore(entry.rstrip(), cat, n_gt, n_pred, iou, match, gt_missing, pred_missing))
    return Result.from_frames(frames, thresholds, _params(thresholds, width, size))


@_hands_over
def evaluate_files(anno_dir: str | os.PathLike, detect_dir: str | os.PathLike,
                   list_file: str | os.PathLike | None = None, *,
                   iou_thresholds: str | float | Sequence[float] = (0.5,), width: int = DEFAULT_WIDTH,
                   image_size: Sequence[int] = DEFAULT_SIZE, workers: int = 1, category: str | None = None) -> Result:
    """The C++ ``evaluate -a ANNO -d DETECT -l LIST`` over the native files, for many thresholds at once.

    ``anno_dir`` is the ground truth, ``detect_dir`` the predictions, ``list_file`` the image list (default
    ``anno_dir/list/test.txt``, as ``lanebench evaluate culane`` without ``--list``).

    File names are ``anno_dir + entry`` and ``detect_dir + entry`` (cut at the entry's last ``.`` plus
    ``.lines.txt``) by plain string concatenation, as the C++ builds them: pass the directories with their
    trailing ``/`` when the list entries have no leading one.  A file that cannot be opened is an image without
    lanes, as in the C++; the result counts them (:attr:`Result.missing_annotations`,
    :attr:`Result.missing_predictions`).  ``category`` labels every image (the ``total`` group is always there).
    ``impl="laneatt"`` / ``"continuous"``: LaneATT's metric, with its own file rules.
    """
    thresholds = parse_iou_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    if list_file is None:
        list_file = os.path.join(os.fspath(anno_dir), "list", "test.txt")
    entries = _read_list_checked(os.fspath(list_file))
    return _score_entries([(category, entries)], os.fspath(anno_dir), os.fspath(detect_dir), thresholds, width,
                          size, workers)


@_hands_over
def evaluate_splits(anno_dir: str | os.PathLike, detect_dir: str | os.PathLike, split_dir: str | os.PathLike, *,
                    iou_thresholds: str | float | Sequence[float] = (0.5,), width: int = DEFAULT_WIDTH,
                    image_size: Sequence[int] = DEFAULT_SIZE, workers: int = 1) -> Result:
    """The nine category lists of ``split_dir`` (``test0_normal.txt`` ... ``test8_night.txt``, as ``Run.sh``).

    Each category is a group of the result; ``total`` is their sum (``calTotal.m``).  An image listed in two
    lists counts in both, as two runs of the C++ would count it; it is read and scored once.  ``impl``: as
    :func:`evaluate_files`.
    """
    thresholds = parse_iou_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    groups = []
    for cat, name in zip(CATEGORIES, SPLIT_LISTS, strict=True):
        groups.append((cat, _read_list_checked(os.path.join(os.fspath(split_dir), name))))
    return _score_entries(groups, os.fspath(anno_dir), os.fspath(detect_dir), thresholds, width, size, workers)


# ---------------------------------------------------------------------------------------------------------------
# command line hook (lanebench evaluate culane)
# ---------------------------------------------------------------------------------------------------------------


def add_arguments(parser) -> None:
    """Options of ``lanebench evaluate culane``."""
    parser.add_argument("--gt", required=True, help="annotation directory (the C++ -a). As in the C++, the "
                        "annotation file is GT + list entry by plain string concatenation, so GT needs its "
                        "trailing '/' when the entries have no leading one (the category lists of --split-dir have "
                        "none: --gt DATA/, not --gt DATA); a file not found counts as an image without lanes and "
                        "is reported")
    parser.add_argument("--pred", required=True, help="detection directory (the C++ -d), laid out like --gt and "
                        "joined to the list entries the same way (trailing '/' needed when the entries have no "
                        "leading one); a missing prediction file counts as no detections (all FN) and is reported")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--list", dest="list_file", help="image list (the C++ -l; default: GT/list/test.txt)")
    which.add_argument("--split-dir", help="folder with the nine category lists test0_normal.txt ... "
                       "test8_night.txt (as Run.sh): one row per category and their total (calTotal.m)")
    parser.add_argument("--iou", default="0.5", help="IoU threshold(s): 0.5, 0.5,0.75 or 0.5:0.95:0.05 "
                        "(TP when IoU > threshold; default 0.5)")
    parser.add_argument("--width", type=int, default=DEFAULT_WIDTH, help="lane width in pixels (the C++ -w, "
                        "default 30)")
    parser.add_argument("--size", default="1640x590", help="drawing canvas WxH (the C++ -c and -r, default "
                        "1640x590)")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--impl", choices=(*IMPLS, "all"), default="official", help="scorer: official (the SCNN "
                        "C++ tool, default), laneatt (LaneATT's utils/culane_metric.py, raster IoU), continuous (the "
                        "same script's shapely IoU), all (one row per scorer and its difference from official)")


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must be WxH, e.g. 1640x590, got {text!r}") from None
    return h, w


def _check_dir(path: str, option: str, what: str) -> None:
    """Refuse a ``--gt`` / ``--pred`` that is not a folder: the C++ would score every file as missing."""
    if not os.path.isdir(path):
        reason = "does not exist" if not os.path.exists(path) else "is not a directory"
        score = "every detection a FP" if option == "--gt" else "every annotated lane a FN"
        raise LaneFormatError(path, None, f"{option} {reason}; the official tool would silently read no {what} "
                              f"and count {score}")


def _missing_warning(result: Result, folder: str, option: str, missing: str, what: str,
                     listed: str | None = None) -> str | None:
    """The stderr line for files that could not be opened under ``folder`` (None when none), suggesting the
    trailing ``/`` exactly when it would make some of those files exist; when most are missing, it also says how
    many ``.lines.txt`` files the folder does hold and which list (``listed``) asked for the others."""
    lost = [f.image_path for f in result.frames if getattr(f, missing)]
    if not lost:
        return None
    text = (f"warning: {len(lost)} of {len(result.frames)} {what} files were not found under {folder} (the official "
            f"tool counts them as images without {'lanes' if what == 'annotation' else 'detections'})")
    fixed = 0
    if not folder.endswith("/"):
        # evaluate.cpp builds DIR + entry by string concatenation: an entry without a leading '/' needs DIR/
        fixed = sum(1 for e in lost if not e.startswith("/") and os.path.isfile(folder + "/" + annotation_name(e)))
        if fixed:
            text += (f"; the list entries have no leading '/' and {fixed} of these exist with one: did you mean "
                     f"{option} {folder}/ ?")
    if what == "prediction" and not fixed and 2 * len(lost) > len(result.frames) and os.path.isdir(folder):
        # most are missing, and not for want of a '/': the wrong folder, or predictions made for another list
        held = sum(1 for _, _, names in os.walk(folder) for n in names if n.endswith(".lines.txt"))
        text += (f"; the folder holds {held} .lines.txt file{'' if held == 1 else 's'} in all"
                 + (f", the list is {listed}" if listed else ""))
    return text


def run_cli(args):
    """Evaluate the files named by ``args`` (see :func:`add_arguments`).

    ``--gt`` and ``--pred`` must be existing folders; files that cannot be opened are counted as the C++ counts
    them (no lanes), with a warning on stderr.
    """
    thresholds = parse_iou_thresholds(args.iou)
    size = _parse_size(args.size)
    _check_dir(args.gt, "--gt", "annotation file")
    _check_dir(args.pred, "--pred", "prediction file")
    common = {"iou_thresholds": thresholds, "width": args.width, "image_size": size, "workers": args.workers}
    impl = getattr(args, "impl", "official")
    runners = (evaluate_splits, evaluate_files)
    if impl == "all":
        from lanebench.evaluators import culane_compare

        runners = (culane_compare.compare_splits, culane_compare.compare_files)
    else:
        common["impl"] = impl
    inputs = {"gt": args.gt, "pred": args.pred}
    if args.split_dir:
        result = runners[0](args.gt, args.pred, args.split_dir, **common)
        inputs["split_dir"] = args.split_dir
        listed = f"the category lists of {args.split_dir}"
    else:
        list_file = args.list_file or os.path.join(args.gt, "list", "test.txt")
        result = runners[1](args.gt, args.pred, list_file, **common)
        inputs["list"] = list_file
        listed = list_file
    # the official scorer's result (also inside --impl all); LaneATT's scorer fails on a missing file instead
    official = result if isinstance(result, Result) else getattr(result, "results", {}).get("official")
    warnings: list[str] = []
    if isinstance(official, Result):
        for folder, option, missing, what in ((args.gt, "--gt", "gt_missing", "annotation"),
                                              (args.pred, "--pred", "pred_missing", "prediction")):
            warning = _missing_warning(official, folder, option, missing, what, listed)
            if warning:
                warnings.append(warning)
    lost = official.missing_predictions if isinstance(official, Result) else 0
    return Evaluation(result=result, parameters=dict(result.params), inputs=inputs, warnings=tuple(warnings),
                      missing_predictions=lost)



# ---------------------------------------------------------------------------------------------------------------
# the other benchmark hooks (lanebench table, lanebench show, the trainer's validation)
# ---------------------------------------------------------------------------------------------------------------

#: Evaluator group -> the paper table's column key (``cross`` is read as its FP count: the category has no lanes).
TABLE_GROUPS: Mapping[str, str] = {"total": "total_f1", "normal": "normal", "crowd": "crowded", "hlight": "dazzle",
                                   "shadow": "shadow", "noline": "no_line", "arrow": "arrow", "curve": "curve",
                                   "night": "night"}


def _table_f1(counts: Mapping[str, Any]) -> float | None:
    """F1 in % of one group: the C++'s -nan (no TP, something to count) is 0; -1 (nothing at all) is not
    reported."""
    f1 = counts.get("f1")
    if f1 is None or (isinstance(f1, float) and math.isnan(f1)):
        return 0.0 if counts.get("tp") == 0 and (counts.get("fp", 0) or counts.get("fn", 0)) else None
    return None if f1 < 0 else 100.0 * float(f1)


def table_metrics(metrics: Mapping[str, Any], *, iou: float = 0.5, **options: Any) -> dict[str, float | None] | None:
    """The ``lanebench table`` numbers (F1 in % per category, the Cross FP count) of :meth:`Result.metrics` at IoU
    threshold ``iou``, or None when ``metrics`` is not a CULane result.

    >>> m = {"groups": {"total": {"0.5": {"tp": 3, "fp": 1, "fn": 1, "f1": 0.75}},
    ...                 "cross": {"0.5": {"tp": 0, "fp": 7, "fn": 0, "f1": float("nan")}}}}
    >>> table_metrics(m)
    {'total_f1': 75.0, 'cross_fp': 7}
    """
    groups = metrics.get("groups")
    if not isinstance(groups, Mapping):
        return None
    key = _tkey(iou)
    out: dict[str, float | None] = {}
    for group, by_t in groups.items():
        if key not in by_t:
            raise ValueError(f"no CULane results at IoU {key}; the file has {', '.join(by_t)} (use --iou)")
        counts = by_t[key]
        if group in TABLE_GROUPS:
            out[TABLE_GROUPS[group]] = _table_f1(counts)
        if group == "cross":
            out["cross_fp"] = counts.get("fp")
    return out


def _plain(v: float) -> float:
    v = float(v)
    return v if v == v and v >= 0 and v != float("inf") else 0.0


def validation_metrics(gt_frames: Iterable, pred_frames: Iterable, *,
                       iou_thresholds: str | float | Sequence[float] = (0.5,)) -> dict[str, float]:
    """Plain floats for a training loop's log, at the first threshold: ``f1``, ``precision``, ``recall``, ``tp``,
    ``fp``, ``fn`` (lane width 30; the C++'s NaN F of "no true positive" and its -1 ratios of empty sets are 0)."""
    thresholds = parse_iou_thresholds(iou_thresholds)
    return result_metrics(evaluate(gt_frames, pred_frames, iou_thresholds=thresholds[:1]), iou_thresholds=thresholds)


def result_metrics(result: Result, *, iou_thresholds: str | float | Sequence[float] = (0.5,)) -> dict[str, float]:
    """:func:`validation_metrics` of a result already computed (e.g. merged across ranks by
    :class:`lanebench.torch_metric.LaneMetric`), at its first threshold."""
    t = parse_iou_thresholds(iou_thresholds)[0]
    c = result.get(TOTAL, t)
    return {"f1": _plain(c.f1), "precision": _plain(c.precision), "recall": _plain(c.recall), "tp": float(c.tp),
            "fp": float(c.fp), "fn": float(c.fn)}


def frame_matches(row: Mapping[str, Any], gt_lanes: Sequence[Any], pred_lanes: Sequence[Any], *,
                  threshold: float = 0.5) -> Any:
    """The :class:`lanebench.matches.FrameMatches` of one per-frame row (:meth:`Result.per_frame_rows`).

    ``gt_lanes`` / ``pred_lanes`` are the image's lanes in file order, as the evaluator read them.  A pair of the
    Kuhn-Munkres match is a true positive when its IoU is above ``threshold`` (the C++'s strict ``>``).

    >>> row = {"image_path": "a.jpg", "category": "curve", "matches": [[0, 1, 0.8], [1, 0, 0.3]]}
    >>> m = frame_matches(row, [[(0, 0), (1, 1)]] * 2, [[(0, 0), (1, 1)]] * 3)
    >>> m.gt_matched, m.pred_matched, (m.tp, m.fp, m.fn), m.note
    ((True, False), (False, True, False), (1, 2, 1), 'IoU > 0.5, curve')
    """
    from lanebench.matches import from_pairs

    pairs = [(i, j, v) for i, j, v in row.get("matches", ()) if v is not None and v > threshold]
    note = f"IoU > {_tkey(threshold)}" + (f", {row['category']}" if row.get("category") else "")
    return from_pairs(row["image_path"], gt_lanes, pred_lanes, pairs, note=note)


def _dir(path: str) -> str:
    return path if path.endswith(("/", "\\")) else path + "/"


def show_matches(args) -> tuple[list[tuple[Any, str]], str]:
    """``lanebench show lanes``: the matches of every listed image and where its picture is.

    ``args``: ``gt``, ``pred`` (folders; a ``/`` is put between folder and list entry, so both list styles work),
    ``list_file`` or ``split_dir``, ``iou``, ``workers``, ``root`` (default ``gt``).
    """
    from lanebench.evaluators.culane_io import read_lane_file

    # the C++ joins folder + list entry as strings; a '/' between them makes both list styles work
    gt, pred = _dir(args.gt), _dir(args.pred)
    opts = {"iou_thresholds": (args.iou,), "workers": args.workers}
    if getattr(args, "split_dir", None):
        result = evaluate_splits(gt, pred, args.split_dir, **opts)
    else:
        result = evaluate_files(gt, pred, getattr(args, "list_file", None) or os.path.join(args.gt, "list", "test.txt"),
                                **opts)
    root = args.root or args.gt
    out = []
    for row in result.per_frame_rows():
        name = annotation_name(row["image_path"])
        m = frame_matches(row, read_lane_file(gt + name), read_lane_file(pred + name), threshold=args.iou)
        out.append((m, os.path.join(root, row["image_path"].strip().lstrip("/"))))
    return out, f"the CULane evaluator (official C++ rules, IoU > {args.iou:g})"
