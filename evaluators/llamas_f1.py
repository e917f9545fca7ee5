"""LLAMAS lane F1: the official ``culane_metric/evaluate.py`` of karstenBehrendt/unsupervised_llamas, exactly.

What is reproduced (commit 9b99f46, the version with the 2022 duplicate-point fix):

* **Ground truth** per image: the official per-row lanes ``[l1, l0, r0, r1]`` (see
  :mod:`lanebench.converters.llamas_lanes`); a lane is kept when more than one of its 717 rows has ``x >= 0``;
  ``add_ys`` then keeps rows 300..716 with ``x >= 0`` and **asserts** that more than one is left (a lane that
  lies above row 300 only makes the original fail: :class:`OfficialToolError`, ``original="AssertionError"``).
  The polyline is these per-row points, not interpolated.
* **Predictions**: ``.lines.txt`` lanes with fewer than 2 points are ignored (``load_prediction``); consecutive
  duplicate points are removed (the original warns once per point; here they are counted in
  ``FrameScore.duplicates_removed``, nothing is printed or warned); then ``splprep(s=0, k=min(3, n - 1))`` and
  ``splev`` at ``linspace(0, 1, 50)``: 50 points per lane in total.  A lane left with one point after the
  duplicate removal makes ``splprep`` fail (``TypeError``).
* **IoU** (``impl="official"``): every lane drawn with ``cv2.line`` (colour 1, thickness 30) segment by segment
  on a 717 x 1276 ``uint8`` image after ``astype(np.int32)`` (truncation toward zero), IoU =
  ``(a & b).sum() / (a | b).sum()``.  Here each lane is drawn once with ``cv2.polylines`` (the same OpenCV
  ``ThickLine`` calls, so the same pixels) on a canvas cropped to the lane's bounding box; intersections are
  counted where two boxes overlap.  ``impl="continuous"`` is the original's ``--unofficial`` mode (shapely
  buffers of 15 px, round caps, mitre joins, clipped to the image polygon); ``impl="laneatt"`` is LaneATT's
  copy ``utils/llamas_metric.py`` (no duplicate removal: a consecutive duplicate makes ``splprep`` fail with
  ``ValueError: Invalid inputs.``).
* **Matching**: ``scipy.optimize.linear_sum_assignment(1 - IoU)``, a pair is a true positive when IoU > t
  (strict).  ``FP = predictions - TP``, ``FN = ground truth - TP``; no prediction: ``FN = ground truth``; no
  ground truth: ``FP = predictions``.  Totals over images; ``P = R = F1 = 0`` when ``TP = 0``.
* Several IoU thresholds are scored in one pass (the assignment does not depend on the threshold).

Input the original cannot score raises :class:`OfficialToolError` with the exception the original raises
(``original``): a missing prediction, an upper-only lane, a one-point lane after duplicate removal, an IoU of
0/0 (``linear_sum_assignment`` rejects the NaN).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from lanebench.converters.llamas import (
    frame_key,
    image_path_for_label,
    label_key,
    prediction_lanes,
    read_lines_txt,
    read_lines_txts,
    walk_labels,
)
from lanebench.converters.llamas_lanes import (
    FOUR_LANES,
    IMAGE_HEIGHT,
    IMAGE_WIDTH,
    points_to_row_values,
)
from lanebench.errors import LaneFormatError, OfficialToolError
from lanebench.evaluation import summary_frame
from lanebench.evaluators.culane_raster import Rasteriser, block_iou_values
from lanebench.evaluators.laneatt_metric import (
    BitmapMask,
    F1Counts,
    interpolate_lane,
    interpolate_lane_quiet,
    intersection_area,
)
from lanebench.evaluators.llamas_raster import mask_table
from lanebench.evaluators.llamas_regression import batched_lane_values
from lanebench.frame import Frame
from lanebench.parallel import map_chunks, run_chunked
from lanebench.scipy_compiled import linear_sum_assignment

__all__ = [
    "IMPLS", "F1Counts", "F1Result", "FrameScore", "continuous_ious", "evaluate", "evaluate_files", "gt_polylines",
    "gt_polylines_from_values", "interpolate_lane", "parse_thresholds", "prediction_path", "raster_ious",
    "remove_consecutive_duplicates", "score_image",
]

IMPLS = ("official", "laneatt", "continuous")
GT_FIRST_ROW = 300  # add_ys: xs[300:]
DEFAULT_WIDTH = 30


# ---------------------------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class FrameScore:
    """The partial result of one image.

    ``tp`` has one entry per threshold of the evaluation; ``matches`` are the assignment's pairs
    ``(prediction index, ground-truth index, IoU)`` (indices into the scored lanes: predictions with >= 2 points
    in file order, ground truth in the order l1, l0, r0, r1 of the lanes that are present).
    """

    key: str
    n_pred: int
    n_gt: int
    tp: tuple[int, ...]
    matches: tuple[tuple[int, int, float], ...] = ()
    gt_ids: tuple[str, ...] = ()
    short_pred_lanes: int = 0
    duplicates_removed: int = 0
    image_path: str = ""  #: the image (the frame's path, or the label's image path); '' when not known

    def counts(self, index: int) -> F1Counts:
        """The counts at the ``index``-th threshold."""
        tp = self.tp[index]
        return F1Counts(tp, self.n_pred - tp, self.n_gt - tp)


@dataclass(frozen=True)
class F1Result:
    """Lane F1 over a set of images, at one or more IoU thresholds; merge partial results with :meth:`merge`."""

    thresholds: tuple[float, ...]
    images: tuple[FrameScore, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "thresholds", tuple(float(t) for t in self.thresholds))
        object.__setattr__(self, "images", tuple(self.images))
        object.__setattr__(self, "params", dict(self.params))

    def _index(self, iou: float | None) -> int:
        if iou is None:
            return 0
        for i, t in enumerate(self.thresholds):
            if math.isclose(t, iou, rel_tol=0, abs_tol=1e-9):
                return i
        raise KeyError(f"IoU threshold {iou} was not evaluated (thresholds: {list(self.thresholds)})")

    def counts(self, iou: float | None = None) -> F1Counts:
        """Total counts at threshold ``iou`` (default: the first threshold)."""
        i = self._index(iou)
        tp = sum(im.tp[i] for im in self.images)
        return F1Counts(tp, sum(im.n_pred for im in self.images) - tp, sum(im.n_gt for im in self.images) - tp)

    @property
    def protocol(self) -> Any:
        """How these numbers were computed (:class:`lanebench.protocol.Protocol`): scorer, lane width, thresholds
        (the metric is the lane F1; the label folder is filled in by ``lanebench evaluate`` from its inputs)."""
        from lanebench.evaluators.llamas import VERSION
        from lanebench.protocol import Protocol

        return Protocol("llamas", scorer=str(self.params.get("impl", "official")), scorer_version=VERSION,
                        lane_width=self.params.get("width", DEFAULT_WIDTH), iou_thresholds=self.thresholds,
                        options={"metric": "f1"})

    @property
    def by_threshold(self) -> dict[float, F1Counts]:
        """``{threshold: F1Counts}``."""
        return {t: self.counts(t) for t in self.thresholds}

    @property
    def duplicates_removed(self) -> int:
        """Consecutive duplicate prediction points removed (one ``warnings.warn`` each in the original)."""
        return sum(im.duplicates_removed for im in self.images)

    @property
    def short_pred_lanes(self) -> int:
        """Prediction lanes ignored for having fewer than 2 points."""
        return sum(im.short_pred_lanes for im in self.images)

    def merge(self, other: F1Result) -> F1Result:
        """The result over the images of both (same thresholds required)."""
        if self.thresholds != other.thresholds:
            raise ValueError("cannot merge results evaluated at different IoU thresholds")
        return F1Result(self.thresholds, self.images + other.images, self.params)

    def official_text(self, iou: float | None = None) -> str:
        """What the original prints for threshold ``iou``: ``TP: n`` ... ``F1: x.xxxx`` between ``=`` lines."""
        c = self.counts(iou)
        header = "=" * 20 + " Results" + "=" * 20
        rows = [header]
        for name, value in (("TP", c.tp), ("FP", c.fp), ("FN", c.fn), ("Precision", c.precision),
                            ("Recall", c.recall), ("F1", c.f1)):
            rows.append(f"{name}: {value:.4f}" if isinstance(value, float) else f"{name}: {value}")
        rows.append("=" * len(header))
        return "\n".join(rows)

    def format(self) -> str:
        """A readable table: one row per IoU threshold."""
        impl = self.params.get("impl", "official")
        head = (f"LLAMAS lane F1 ({impl}; width {self.params.get('width', DEFAULT_WIDTH)}; "
                f"{len(self.images)} images)")
        lines = [head, f"{'IoU':>5} {'TP':>7} {'FP':>7} {'FN':>7} {'Precision':>10} {'Recall':>10} {'F1':>10}"]
        for t in self.thresholds:
            c = self.counts(t)
            lines.append(f"{t:>5.2f} {c.tp:>7d} {c.fp:>7d} {c.fn:>7d} {c.precision:>10.6f} {c.recall:>10.6f} "
                         f"{c.f1:>10.6f}")
        if len(self.thresholds) > 1:
            mean_f1 = sum(self.counts(t).f1 for t in self.thresholds) / len(self.thresholds)
            lines.append(f"mean F1 over the {len(self.thresholds)} thresholds: {mean_f1:.6f}")
        if self.duplicates_removed:
            lines.append(f"consecutive duplicate prediction points removed: {self.duplicates_removed}")
        if self.short_pred_lanes:
            lines.append(f"prediction lanes with fewer than 2 points (ignored): {self.short_pred_lanes}")
        return "\n".join(lines)

    def metrics(self) -> dict[str, Any]:
        """All metrics, JSON-serialisable."""
        return {
            "benchmark": "llamas", "metric": "f1", "params": dict(self.params), "images": len(self.images),
            "duplicates_removed": self.duplicates_removed, "short_pred_lanes": self.short_pred_lanes,
            "thresholds": [
                {"iou": t, "TP": c.tp, "FP": c.fp, "FN": c.fn, "Precision": c.precision, "Recall": c.recall,
                 "F1": c.f1} for t, c in self.by_threshold.items()
            ],
        }

    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per threshold: ``iou, TP, FP, FN, Precision, Recall, F1``."""
        return [dict(row) for row in self.metrics()["thresholds"]]

    def to_frame(self):
        """The summary rows as a pandas DataFrame (one row per threshold)."""
        return summary_frame(self)

    def per_frame_rows(self) -> list[dict[str, Any]]:
        """Per image: ``image_path``, ``key`` (``<sequence>/<timestamp>``), TP/FP/FN at each threshold and the
        assignment's pairs."""
        out = []
        for im in self.images:
            rec: dict[str, Any] = {"image_path": im.image_path or im.key, "gt_lanes": im.n_gt,
                                   "pred_lanes": im.n_pred, "key": im.key, "gt_ids": list(im.gt_ids)}
            for i, t in enumerate(self.thresholds):
                c = im.counts(i)
                rec[f"tp@{t:g}"], rec[f"fp@{t:g}"], rec[f"fn@{t:g}"] = c.tp, c.fp, c.fn
            rec["matches"] = [{"pred": p, "gt": g, "iou": iou} for p, g, iou in im.matches]
            if im.duplicates_removed:
                rec["duplicates_removed"] = im.duplicates_removed
            if im.short_pred_lanes:
                rec["short_pred_lanes"] = im.short_pred_lanes
            out.append(rec)
        return out


# ---------------------------------------------------------------------------------------------------------------
# ground truth and predictions of one image


def parse_thresholds(text: str | float | Sequence[float]) -> tuple[float, ...]:
    """IoU thresholds from ``0.5``, ``"0.5,0.75"`` or ``"0.5:0.95:0.05"`` (start:stop:step, stop included).

    >>> parse_thresholds("0.5:0.95:0.05")[-1], len(parse_thresholds("0.5:0.95:0.05"))
    (0.95, 10)
    >>> parse_thresholds("0.5,0.75")
    (0.5, 0.75)
    """
    if isinstance(text, (int, float)):
        values: list[float] = [float(text)]
    elif isinstance(text, str):
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            if step <= 0:
                raise ValueError("the step of an IoU range must be positive")
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            values = [round(start + i * step, 10) for i in range(n)]
        else:
            values = [float(v) for v in text.split(",") if v.strip()]
    else:
        values = [float(v) for v in text]
    if not values or not all(0 <= v <= 1 for v in values):
        raise ValueError(f"IoU thresholds must lie in [0, 1], got {text!r}")
    return tuple(values)


def gt_polylines(frame: Frame) -> tuple[list[np.ndarray], list[str]]:
    """The ground-truth polylines the original scores for one image, and their lane ids.

    The lanes ``l1, l0, r0, r1`` (by ``lane_attrs["lane_id"]``; the last of equal ids wins) with more than one
    row ``x >= 0``; each as its points on rows 300..716 with ``x >= 0``, top to bottom.
    """
    by_id: dict[str, np.ndarray] = {}
    for lane, attrs in zip(frame.lanes, frame.lane_attrs, strict=True):
        lane_id = attrs.get("lane_id")
        if lane_id in FOUR_LANES:
            by_id[lane_id] = lane
    values = np.full((len(FOUR_LANES), IMAGE_HEIGHT), -1.0)
    for k, lane_id in enumerate(FOUR_LANES):
        if lane_id in by_id:
            try:
                values[k] = points_to_row_values(by_id[lane_id])
            except ValueError as exc:
                raise OfficialToolError(frame.image_path, None, f"lane {lane_id!r}: {exc}",
                                        original="ValueError") from None
    return gt_polylines_from_values(values, path=frame.image_path)


def gt_polylines_from_values(values: np.ndarray, *, path: str = "<label>") -> tuple[list[np.ndarray], list[str]]:
    """:func:`gt_polylines` of the ``(4, 717)`` row values ``[l1, l0, r0, r1]`` (-1 = no value).

    >>> v = np.full((4, 717), -1.0); v[1, 299:302] = [5.0, 6.0, 7.0]
    >>> lanes, ids = gt_polylines_from_values(v)
    >>> ids, lanes[0].tolist()
    (['l0'], [[6.0, 300.0], [7.0, 301.0]])
    """
    out, err = _gt_polylines_many([values], [path])
    if err is not None:
        raise err[1]
    return out[0]


def _gt_polylines_many(values: Sequence[np.ndarray], paths: Sequence[str]
                       ) -> tuple[list[tuple[list[np.ndarray], list[str]]], tuple[int, OfficialToolError] | None]:
    """:func:`gt_polylines_from_values` of several labels' row values, in order, until the first that fails: the
    polylines of the labels before it and ``(its index, its error)`` (``None`` when all succeed).  The valid rows
    of all the labels are found in one pass (per label, numpy's fixed cost was most of the work); each lane is a
    view of one array of the batch's points."""
    if not len(values):
        return [], None
    v = np.stack(values)  # (labels, 4, 717)
    valid = v >= 0
    counts = valid.sum(axis=2).tolist()
    tail = valid[:, :, GT_FIRST_ROW:]
    sizes = tail.sum(axis=2)
    b, k, r = np.nonzero(tail)  # (label, lane, row) in that order, rows ascending
    rows = r + GT_FIRST_ROW
    pts = np.stack([v[b, k, rows], rows.astype(np.float64)], axis=1)
    start = np.zeros(sizes.size + 1, np.int64)
    np.cumsum(sizes.ravel(), out=start[1:])
    start, sizes = start.tolist(), sizes.tolist()
    out = []
    for i in range(len(values)):
        lanes, ids = [], []
        for j, lane_id in enumerate(FOUR_LANES):
            if counts[i][j] <= 1:  # "lanes annotated with a single point are ignored"
                continue
            m = sizes[i][j]
            if m <= 1:
                return out, (i, OfficialToolError(
                    paths[i], None, f"lane {lane_id!r} has {m} valid row(s) in rows 300..716 although it has more "
                    "above: the official add_ys asserts len(xs) > 1", original="AssertionError"))
            a = start[i * len(FOUR_LANES) + j]
            lanes.append(pts[a : a + m])
            ids.append(lane_id)
        out.append((lanes, ids))
    return out, None


def remove_consecutive_duplicates(points: np.ndarray) -> tuple[np.ndarray, int]:
    """``remove_consecutive_duplicates``: drop points equal to the one before; return them and how many went.

    >>> pts, n = remove_consecutive_duplicates(np.array([[0, 1], [0, 1], [2, 3], [0, 1]], float))
    >>> pts.tolist(), n
    ([[0.0, 1.0], [2.0, 3.0], [0.0, 1.0]], 1)
    """
    if len(points) < 2:
        return points, 0
    differ = points[1:] != points[:-1]
    moved = differ[:, 0] | differ[:, 1]  # point k + 1 differs from point k
    if moved.all():  # (most lanes: no copy)
        return points, 0
    keep = np.concatenate(([True], moved))
    return points[keep], len(points) - int(np.count_nonzero(keep))


def _int32_points(lane: np.ndarray) -> np.ndarray:
    """``lane.astype(np.int32)``: truncation toward zero (out-of-range values wrap as numpy casts them)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.ascontiguousarray(np.asarray(lane, dtype=np.float64).astype(np.int32))


def raster_ious(pred: Sequence[np.ndarray], gt: Sequence[np.ndarray], *, width: int = DEFAULT_WIDTH,
                path: str = "<image>") -> np.ndarray:
    """``discrete_cross_iou``: IoU of every prediction (rows) with every ground-truth lane (columns).

    The masks are the pixels ``draw_lane`` draws (``cv2.line`` per segment, thickness ``width``, on 717 x 1276),
    see :mod:`lanebench.evaluators.llamas_raster`; IoU = intersection / union pixel counts.
    """
    ious = _raster_ious_many([(pred, gt)], width)[0]
    if np.isnan(ious).any():
        raise _nan_error(ious, path)
    return ious


def _nan_error(ious: np.ndarray, path: str) -> OfficialToolError:
    i, j = (int(v) for v in np.argwhere(np.isnan(ious))[0])  # the first pair in the original's loop order
    return OfficialToolError(path, None, f"prediction {i} and ground-truth lane {j} both lie outside the image: "
                             "IoU 0/0 is NaN, which linear_sum_assignment rejects", original="ValueError")


def _raster_ious_many(images: Sequence[tuple[Sequence[np.ndarray], Sequence[np.ndarray]]], width: int, *,
                      batch: int = 256) -> list[np.ndarray]:
    """:func:`raster_ious` of many ``(pred, gt)`` images (NaN for 0/0, not raised): their lanes drawn into one
    mask table per ``batch`` images and counted in one kernel call (:func:`.llamas_raster.mask_table`), or mask
    by mask with ``cv2`` where the numba kernels are off (``LANEBENCH_JIT=0``); the same values."""
    # (the emulation draws thick lines only: a 1 px lane is cv2's, mask by mask, as without numba)
    ras = Rasteriser((IMAGE_HEIGHT, IMAGE_WIDTH), width) if width >= 2 else None
    out: list[np.ndarray] = []
    if ras is None or not ras.compiled:
        for pred, gt in images:
            pm = [BitmapMask(_int32_points(p), width) for p in pred]
            gm = [BitmapMask(_int32_points(g), width) for g in gt]
            ious = np.zeros((len(pm), len(gm)))
            for i, a in enumerate(pm):
                for j, b in enumerate(gm):
                    inter = intersection_area(a, b)
                    union = a.area + b.area - inter
                    ious[i, j] = inter / union if union else math.nan
            out.append(ious)
        return out
    for a in range(0, len(images), batch):
        part = images[a : a + batch]
        flat = [np.asarray(lane, dtype=np.float64).reshape(-1, 2) for pred, gt in part for lane in (*pred, *gt)]
        counts = np.fromiter((len(a) for a in flat), np.int64, len(flat))
        pts = _int32_points(np.concatenate(flat)) if flat else np.zeros((0, 2), np.int32)  # one cast a batch
        table, row = mask_table(pts, counts, ras)
        blocks, k = [], 0
        for pred, gt in part:
            blocks.append((row[k : k + len(pred)], row[k + len(pred) : k + len(pred) + len(gt)]))
            k += len(pred) + len(gt)
        values, shapes = block_iou_values(table, blocks)
        k = 0
        for m, n in shapes:
            out.append(values[k : k + m * n].reshape(m, n))
            k += m * n
    return out


def continuous_ious(pred: Sequence[np.ndarray], gt: Sequence[np.ndarray], *, width: int = DEFAULT_WIDTH,
                    path: str = "<image>") -> np.ndarray:
    """``continuous_cross_iou`` (``--unofficial``): shapely buffers clipped to the image polygon."""
    import shapely

    h, w = IMAGE_HEIGHT, IMAGE_WIDTH
    image = shapely.Polygon([(0, 0), (0, h - 1), (w - 1, h - 1), (w - 1, 0)])

    def shapes(lanes: Sequence[np.ndarray]) -> np.ndarray:
        lines = np.empty(len(lanes), dtype=object)
        lines[:] = [shapely.LineString(np.asarray(lane, dtype=np.float64)) for lane in lanes]
        # LineString.buffer(distance=width / 2., cap_style=1, join_style=2): round caps, mitre joins, defaults
        buffered = shapely.buffer(lines, width / 2.0, quad_segs=16, cap_style="round", join_style="mitre",
                                  mitre_limit=5.0)
        return shapely.intersection(buffered, image)

    ps, gs = shapes(pred), shapes(gt)
    inter = shapely.area(shapely.intersection(ps[:, None], gs[None, :]))
    union = shapely.area(shapely.union(ps[:, None], gs[None, :]))
    if (union == 0).any():
        raise OfficialToolError(path, None, "a prediction and a ground-truth lane both lie outside the image: "
                                "the IoU divides 0 by 0", original="ZeroDivisionError")
    return inter / union


def score_image(
    gt: Sequence[np.ndarray],
    pred: Sequence[np.ndarray],
    *,
    thresholds: Sequence[float] = (0.5,),
    width: int = DEFAULT_WIDTH,
    impl: str = "official",
    key: str = "<image>",
    gt_ids: Sequence[str] = (),
    path: str | None = None,
) -> FrameScore:
    """``culane_metric`` for one image: ground-truth polylines (see :func:`gt_polylines`) vs predicted lanes.

    ``pred`` are the lanes as read (lanes with fewer than 2 points are ignored here, as ``load_prediction``
    ignores them).  ``path`` names the prediction in errors (default: ``key``).
    """
    scores, err = _score_items([(key, list(gt), list(gt_ids), list(pred), key if path is None else path)],
                               tuple(thresholds), width, impl)
    if err is not None:
        raise err[1]
    return scores[0]


def _prepare(lanes: Sequence[np.ndarray], impl: str, path: str) -> tuple[list[np.ndarray], int, int]:
    """The scored prediction lanes of an image (splines of the ``(N, 2)`` float lanes of >= 2 points, after the
    duplicate removal but for ``laneatt``), how many lanes were too short, and how many duplicate points went.
    Called where warnings are ignored (FITPACK's do not stop the original)."""
    dups = 0
    interp = []
    for i, lane in enumerate(lanes):
        if len(lane) < 2:
            continue
        if impl != "laneatt":  # the official 2022 fix; LaneATT's copy has no such step
            lane, removed = remove_consecutive_duplicates(lane)
            dups += removed
        interp.append(interpolate_lane_quiet(lane, path=path, line=i + 1))  # i + 1: the lane's .lines.txt line
    return interp, len(lanes) - len(interp), dups


def _score_items(items: Sequence[tuple[str, list[np.ndarray], list[str], list[np.ndarray], str]],
                 thresholds: tuple[float, ...], width: int, impl: str
                 ) -> tuple[list[FrameScore], tuple[int, Exception] | None]:
    """Score ``(key, gt, gt_ids, pred, path)`` items in order; stop at the first image the original cannot score:
    the scores before it and ``(its index, the error)`` (a :class:`LaneFormatError`; any other error an image
    raises is raised, after the images before it are scored).  The IoUs of all images are counted together
    (:func:`_raster_ious_many`), the errors still come image by image as the original's loop meets them."""
    if impl not in IMPLS:
        raise ValueError(f"impl must be one of {', '.join(IMPLS)}, not {impl!r}")
    prepared: list[tuple[list[np.ndarray], int, int]] = []
    err: tuple[int, Exception] | None = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # FITPACK warnings do not stop the original either
        for i, (_, gt, _, pred, path) in enumerate(items):
            try:
                lanes = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in pred]
                n_pred = sum(1 for p in lanes if len(p) >= 2)
                if n_pred == 0 or not gt:  # culane_metric returns before the spline
                    prepared.append(([], len(pred) - n_pred, 0))
                    continue
                prepared.append(_prepare(lanes, impl, path))
            except Exception as exc:  # (any error: an earlier image's 0/0 IoU still comes first, as the original's)
                err = (i, exc)
                break
    scored = [i for i, (interp, _, _) in enumerate(prepared) if interp]
    ious: dict[int, np.ndarray] = {}
    if impl == "continuous":
        for i in scored:
            try:
                ious[i] = continuous_ious(prepared[i][0], items[i][1], width=width, path=items[i][4])
            except LaneFormatError as exc:
                return _finish(items, prepared[:i], ious, thresholds), (i, exc)
    else:
        ious.update(zip(scored, _raster_ious_many([(prepared[i][0], items[i][1]) for i in scored], width),
                        strict=True))
        for i in scored:  # the first 0/0 in image order (it comes before a later image's spline error)
            if np.isnan(ious[i]).any():
                return _finish(items, prepared[:i], ious, thresholds), (i, _nan_error(ious[i], items[i][4]))
    if err is not None and not isinstance(err[1], LaneFormatError):
        raise err[1]  # not an input the original rejects: raised as it is, after the images before it
    return _finish(items, prepared, ious, thresholds), err


def _finish(items: Sequence[tuple[str, list[np.ndarray], list[str], list[np.ndarray], str]],
            prepared: Sequence[tuple[list[np.ndarray], int, int]], ious: Mapping[int, np.ndarray],
            thresholds: tuple[float, ...]) -> list[FrameScore]:
    """The assignment (``linear_sum_assignment(1 - IoU)``) and counts of each prepared image."""
    out = []
    zeros = tuple(0 for _ in thresholds)
    for i, (interp, short, dups) in enumerate(prepared):
        key, gt, gt_ids, _, _ = items[i]
        if not interp:
            out.append(FrameScore(key, len(items[i][3]) - short, len(gt), zeros, (), tuple(gt_ids), short, 0))
            continue
        m = ious[i]
        rows, cols = linear_sum_assignment(1 - m)
        matched = m[rows, cols]
        tp = tuple(int((matched > t).sum()) for t in thresholds)
        matches = tuple((int(r), int(c), float(v)) for r, c, v in zip(rows, cols, matched, strict=True))
        out.append(FrameScore(key, len(interp), len(gt), tp, matches, tuple(gt_ids), short, dups))
    return out


# ---------------------------------------------------------------------------------------------------------------
# many images


def _score_chunk(items: list[tuple[str, list[np.ndarray], list[str], list[np.ndarray]]],
                 thresholds: tuple[float, ...], width: int, impl: str) -> list[FrameScore]:
    scores, err = _score_items([(*item, item[0]) for item in items], thresholds, width, impl)
    if err is not None:
        raise err[1]
    return scores


def run_chunks(items: list, *, thresholds: tuple[float, ...], width: int, impl: str, workers: int) -> list[FrameScore]:
    """Score prepared ``(key, gt, gt_ids, pred)`` items, in order, on ``workers`` processes (joblib)."""
    return run_chunked(_score_chunk, items, max(workers, 1), thresholds, width, impl)  # workers < 1: in-process


def evaluate(
    gt_frames: Iterable[Frame],
    pred_frames: Iterable[Frame],
    *,
    iou_thresholds: float | Sequence[float] | str = 0.5,
    width: int = DEFAULT_WIDTH,
    impl: str = "official",
    workers: int = 1,
) -> F1Result:
    """The official LLAMAS lane F1 of ``pred_frames`` against ``gt_frames`` (pure; inputs are not changed).

    Parameters
    ----------
    gt_frames:
        Frames read from LLAMAS labels (``lanebench.converters.llamas``): per-row lanes with ``lane_id``.
    pred_frames:
        Predicted lanes, paired with the labels by ``<sequence>/<timestamp>`` (the last two components of the
        image path, as the original pairs ``.lines.txt`` files with labels).  Every label needs a prediction:
        a missing one raises :class:`OfficialToolError` (``FileNotFoundError`` in the original).  A frame's lanes are
        scored as ``write_predictions`` writes them (:func:`lanebench.converters.llamas.prediction_lanes`: a
        label's lanes other than ``l1, l0, r0, r1`` are left out), so ground truth given as predictions scores
        F1 = 1, as its files would.
    iou_thresholds:
        One threshold or several (``0.5``, ``(0.5, 0.75)``, ``"0.5:0.95:0.05"``; a result per threshold, one
        pass).
    width, impl, workers:
        Lane width in pixels (30); ``"official"``, ``"laneatt"`` or ``"continuous"``; processes.
    """
    thresholds = parse_thresholds(iou_thresholds)
    if impl not in IMPLS:
        raise ValueError(f"impl must be one of {', '.join(IMPLS)}, not {impl!r}")
    preds: dict[str, Frame] = {}
    for f in pred_frames:
        preds[frame_key(f)] = f
    items, paths = [], []
    for g in gt_frames:
        key = frame_key(g)
        paths.append(g.image_path)
        lanes, ids = gt_polylines(g)
        p = preds.get(key)
        if p is None:
            raise OfficialToolError(f"{key}.lines.txt", None, f"no prediction for label {key}",
                                    original="FileNotFoundError")
        items.append((key, lanes, ids, prediction_lanes(p)))
    images = run_chunks(items, thresholds=thresholds, width=width, impl=impl, workers=workers)
    images = [replace(im, image_path=p) for im, p in zip(images, paths, strict=True)]
    return F1Result(thresholds, images, {"impl": impl, "width": width, "iou_thresholds": list(thresholds)})


# ---------------------------------------------------------------------------------------------------------------
# the file-level runner: a label folder and a prediction folder, as the original reads them


def prediction_path(pred_dir: str | os.PathLike[str], label_path: str | os.PathLike[str]) -> str:
    """``os.path.join(pred_dir, get_label_base(label).replace('.json', '.lines.txt'))``, as the original (a
    string: a ``Path`` per label was ~2 % of scoring one)."""
    base = "/".join(os.fspath(label_path).replace("\\", "/").split("/")[-2:])
    return os.path.join(os.fspath(pred_dir), base.replace(".json", ".lines.txt"))


def _file_chunk(labels: list[str], pred_dir: str, thresholds: tuple[float, ...], width: int,
                impl: str) -> tuple[list[FrameScore], tuple[int, int, BaseException] | None]:
    """Score a chunk of label files; stop at the first error, tagged with its phase as the original orders them
    (0: reading labels, 1: reading predictions, 2: scoring) and its position in the chunk."""
    gts = []
    for a, values, err in batched_lane_values(labels):
        polylines, bad = _gt_polylines_many(values, labels[a : a + len(values)])
        gts += polylines
        if bad is not None:
            return [], (0, a + bad[0], bad[1])
        if err is not None:
            if not isinstance(err[1], (LaneFormatError, FileNotFoundError)):
                raise err[1]  # an error the original does not meet either (e.g. a symlink loop): raised as it is
            return [], (0, a + err[0], err[1])
    preds = []
    pred_paths = [prediction_path(pred_dir, path) for path in labels]
    fast = read_lines_txts(pred_paths)
    for i, (path, pred) in enumerate(zip(labels, pred_paths, strict=True)):
        if fast[i] is not None:
            preds.append(fast[i])
            continue
        try:
            preds.append(read_lines_txt(pred))
        except FileNotFoundError as exc:
            return [], (1, i, OfficialToolError(str(pred), None, f"no prediction file for label {label_key(path)}: "
                                                f"{exc}", original="FileNotFoundError"))
        except LaneFormatError as exc:
            return [], (1, i, exc)
    out, err = _score_items([(label_key(path), gt, ids, pred, str(pp)) for path, (gt, ids), pred, pp
                             in zip(labels, gts, preds, pred_paths, strict=True)], thresholds, width, impl)
    if err is not None:
        return [], (2, *err)
    return out, None


def evaluate_files(
    label_dir: str | os.PathLike[str],
    pred_dir: str | os.PathLike[str],
    *,
    iou_thresholds: float | Sequence[float] | str = 0.5,
    width: int = DEFAULT_WIDTH,
    impl: str = "official",
    workers: int = 1,
) -> F1Result:
    """The official lane F1 over a label folder (every ``*.json`` below it) and a ``.lines.txt`` folder.

    ``PRED/<sequence>/<timestamp>.lines.txt`` is the prediction of ``.../<sequence>/<timestamp>.json``.  Errors
    come in the original's order: every label is read first, then every prediction, then the images are scored.
    """
    thresholds = parse_thresholds(iou_thresholds)
    if impl not in IMPLS:
        raise ValueError(f"impl must be one of {', '.join(IMPLS)}, not {impl!r}")
    labels = [str(p) for p in walk_labels(label_dir, sort=False)]
    parts = map_chunks(_file_chunk, labels, max(workers, 1), str(pred_dir), thresholds, width, impl)
    errors = [(err[0], c, err[1], err[2]) for c, (_, err) in enumerate(parts) if err is not None]
    if errors:
        raise min(errors, key=lambda e: e[:3])[3]
    images = [replace(im, image_path=image_path_for_label(path))
              for im, path in zip((im for part, _ in parts for im in part), labels, strict=True)]
    return F1Result(thresholds, images, {"impl": impl, "width": width, "iou_thresholds": list(thresholds)})
